"""The staged search's stopping rule in log-probability units and the presearch parameters of a
blind start (curling.search, curling.runs)."""
import math

import numpy as np
import pytest

from curling.search import search

OFFSET = 3.0e5  # a log_prob as large as a pixelated one (~3e5 on the mock clusters)


class Narrow:
    """A 4-D Gaussian log_prob ``OFFSET - 0.5 |(t - mu) / s|^2`` on the box [-10, 10]^4 (its
    maximum ``OFFSET`` at ``mu``, analytic); ``s`` sets its width."""

    param_names = ("a", "b", "c", "d")
    ndim = 4
    mu = np.array([1.3, -2.1, 0.4, 3.2])

    def __init__(self, s, offset=OFFSET, shift=0.0):
        self.s, self.offset, self.shift = float(s), float(offset), float(shift)
        self.ncall = 0

    def log_prob(self, t):
        self.ncall += 1
        t = np.asarray(t, float)
        if np.any(np.abs(t) > 10):
            return -math.inf
        return self.offset - 0.5 * float(np.sum(((t - self.mu - self.shift) / self.s) ** 2))

    def prior_transform(self, u):
        return -10.0 + 20.0 * np.asarray(u, float)


def _target(found):
    return next(s for s in found.stages if s["name"] == "target")


def test_ftol_stops_the_climb_of_a_large_log_prob_within_ftol_of_the_maximum():
    """A narrow target (sigma 0.01) at log_prob ~ 3e5, climbed from a broad presearch whose
    optimum is 0.05 (5 sigma) off: with ftol = 0.01 the climb ends within a few ftol of the
    analytic maximum in far fewer calls than its budget; the earlier absolute rule (ftol=None,
    xatol = fatol = 1e-7) spends more calls for the same maximum."""
    budget = 1500
    runs = {}
    for ftol in (0.01, None):
        model = Narrow(0.01)
        pre = Narrow(1.0, offset=0.0, shift=0.05)
        found = search(model, presearch=pre, seed=0, ndraw=200, maxiter=30,
                       target_maxiter=budget, ftol=ftol, out=None)
        runs[ftol] = (found, model.ncall)
        # the maximum is OFFSET at mu: within 5 ftol (0.05 in log_prob: 0.3 sigma)
        assert found.log_prob > OFFSET - 0.05, (ftol, found.log_prob)
        assert np.allclose(found.theta, Narrow.mu, atol=0.01)
    new, old = _target(runs[0.01][0]), _target(runs[None][0])
    assert new["ncall"] < 0.5 * old["ncall"], (new, old)
    # a bounded climb: 4 parameters, well under one budget of iterations (each 1-2 calls)
    assert new["ncall"] < budget


def test_ftol_restarts_until_a_run_gains_less_than_ftol():
    """The runs of one climb restart from their best point while they gain more than ftol:
    a loose ftol (1.0) ends a climb of a sharp peak (sigma 1e-3) started 50 sigma away, and it
    still ends within ~ftol of the maximum because each run stops only at a simplex spread
    below ftol."""
    model = Narrow(1e-3)
    pre = Narrow(1.0, offset=0.0, shift=0.05)
    found = search(model, presearch=pre, seed=1, ndraw=200, maxiter=30, target_maxiter=4000,
                   ftol=1.0, out=None)
    assert found.log_prob > OFFSET - 2.0
    assert _target(found)["ncall"] < 2 * 4000


def test_fit_searches_with_ftol_by_default():
    """``curling fit --start search`` stops its climbs in log_prob units (a pixelated climb at
    log_prob ~ 3e5 would otherwise spend its budget); ``search`` itself keeps the tight rule."""
    import inspect

    from curling.runs import SEARCH_FTOL
    assert SEARCH_FTOL == 0.01
    assert inspect.signature(search).parameters["ftol"].default is None


@pytest.mark.parametrize("bad", [0, -0.1, math.inf, math.nan, "0.01", True])
def test_ftol_must_be_a_positive_float(bad):
    with pytest.raises(ValueError, match="ftol must be a finite float > 0"):
        search(Narrow(1.0), seed=0, ftol=bad, out=None)


class _ModelFile:
    """The part of a model file the presearch's parameters read: its default priors."""

    def __init__(self, priors):
        self._priors = priors

    def priors(self):
        return dict(self._priors)


class _Fit:
    def __init__(self, priors):
        self.priors = priors


def test_presearch_of_a_time_delay_fit_frees_only_the_fits_parameters():
    """A time-delay fit frees H0 and fixes Omega_m and w (its ``fit_priors``): the presearch
    likelihoods of its blind start (source and image plane) free halo1's parameters only, so
    that they climb in the cosmology the fit has; a fit with Omega_m free keeps it free in the
    presearch."""
    from curling.likelihoods.time_delay import TimeDelay
    from curling.parameters import Uniform
    from curling.runs import _presearch_free
    base = {"halo1.x": Uniform(-5.0, 5.0), "halo1.sigma": Uniform(200.0, 1500.0),
            "cosmology.omega_m": Uniform(0.05, 1.0), "cosmology.w": Uniform(-2.0, -0.3)}
    mf = _ModelFile(base)
    halo = [k for k in base if k.startswith("halo1.")]
    fit = _Fit(TimeDelay.fit_priors(base))
    for name in ("source_plane", "image_plane"):
        free = _presearch_free(fit, name, mf)
        assert list(free) == halo, (name, list(free))
        assert all(free[k] is fit.priors[k] for k in free)
    with_om = _Fit({**fit.priors, "cosmology.omega_m": base["cosmology.omega_m"]})
    assert list(_presearch_free(with_om, "source_plane", mf)) == halo + ["cosmology.omega_m"]
