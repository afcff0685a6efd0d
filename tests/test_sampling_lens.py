"""Both samplers recover the posterior of a small lens problem, known from a 1-D quadrature."""
import math

import numpy as np
import pytest

import curling


@pytest.fixture(scope="module")
def model():
    """The A2744-like cluster, source-plane likelihood on its observed (noisy) catalogue, only
    halo1's velocity dispersion free (uniform 480-560 km/s)."""
    c = curling.clusters.load("a2744", seed=0)
    return curling.Model(c.mass, [("source_plane", {"images": c.images})],
                         free={"halo1.sigma": curling.Uniform(480.0, 560.0)})


@pytest.fixture(scope="module")
def truth(model):
    """Posterior mean and width by quadrature of exp(log_prob) on a fine grid."""
    s = np.linspace(480.0, 560.0, 8001)
    lp = np.array([model.log_prob([v]) for v in s])
    p = np.exp(lp - lp.max())
    p /= np.trapezoid(p, s)
    mean = np.trapezoid(s * p, s)
    sd = math.sqrt(np.trapezoid((s - mean) ** 2 * p, s))
    assert 3 * sd < min(mean - 480, 560 - mean)   # the posterior is well inside the prior
    return mean, sd


def test_emcee_recovers_the_lens_posterior(model, truth):
    r = model.sample("emcee", nwalkers=16, nsteps=4000, burn=500, seed=3, progress=False)
    mean, sd = truth
    se = sd / math.sqrt(float(r.ess[0]))
    assert abs(r.mean()[0] - mean) < 3 * se
    assert abs(r.std()[0] / sd - 1) < 0.10


def test_dynesty_recovers_the_lens_posterior(model, truth):
    r = model.sample("dynesty", nlive=300, dlogz=0.05, seed=4, progress=False)
    mean, sd = truth
    se = sd / math.sqrt(float(r.ess[0]))
    assert abs(r.mean()[0] - mean) < 3 * se
    assert abs(r.std()[0] / sd - 1) < 0.10
