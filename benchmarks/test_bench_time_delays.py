"""Time-delay benchmark: the ``time_delay`` term added to an image-plane ``Model.log_prob`` on the
A2744-like cluster with its 223 members (halo1's 7 parameters, (omega_m, w) and H0 free) and on
the MACS0138-like lensed-supernova mock (halo1's 7 parameters and H0 free, Omega_m fixed: the
experiment of docs/time_delays.md), and on the latter the pixelated likelihood alone and with the
time-delay term, barycentre and marginal source (its per-call cost sets the length of the
pixelated fit of docs/time_delays.md).

Target: the time-delay term adds <= 10 % to the image-plane call (not asserted: compare the rows
of one group, measured in the same run). Reference row: one elliptical dPIE deflection on
400 x 400 points (the group ``time_delay-reference``), to compare runs on a loaded machine. On
the A2744-like cluster family 1 plays the point source; its delays are the true model's at the
true images.
"""
import numpy as np
import pytest
from astropy import units as u

from curling import DPIE, MassModel, clusters
from curling.data.time_delays import TimeDelays
from curling.likelihoods.image_plane import ImagePlane
from curling.likelihoods.pixelated import Pixelated
from curling.likelihoods.time_delay import TimeDelay
from curling.model import Model
from curling.parameters import Uniform, paper_priors

N_POINTS = 16
N = 400
_g = np.linspace(-36, 36, N)
X, Y = (np.ascontiguousarray(v.ravel()) for v in np.meshgrid(_g, _g))


@pytest.fixture(scope="module")
def a2744():
    return clusters.load("a2744")


@pytest.fixture(scope="module")
def macs0138():
    return clusters.load("macs0138")


def _priors(cluster):
    return dict(paper_priors(cluster.truth), **{"cosmology.h0": Uniform(40.0, 100.0)})


def _priors_h0(cluster):
    """halo1's 7 parameters and H0 (Omega_m and w fixed)."""
    p = {k: v for k, v in paper_priors(cluster.truth).items() if not k.startswith("cosmology.")}
    return dict(p, **{"cosmology.h0": Uniform(40.0, 100.0)})


def _delays(cluster):
    fam = cluster.true_images.families[0]
    t = cluster.mass.time_delays((fam.x, fam.y), fam.z)
    return TimeDelays(fam.ids[1:], t[1:], 2.0, reference=fam.ids[0])


def _thetas(model, cluster):
    """Points around the truth: 1 % of each prior's width."""
    rng = np.random.default_rng(0)
    t0 = model.theta_from(dict(cluster.truth["params"], **{"cosmology.h0": 70.0}))
    lo = np.array([model.priors[k].low for k in model.param_names])
    hi = np.array([model.priors[k].high for k in model.param_names])
    return t0 + 0.01 * (hi - lo) * rng.uniform(-1, 1, (N_POINTS, t0.size))


def _run(benchmark, model, cluster):
    th = _thetas(model, cluster)
    vals = [model.log_prob(t) for t in th]
    benchmark.extra_info["finite_fraction"] = float(np.mean(np.isfinite(vals)))
    it = iter(range(10 ** 12))
    benchmark(lambda: model.log_prob(th[next(it) % N_POINTS]))


@pytest.mark.benchmark(group="time_delay-reference")
def test_reference_dpie_deflection_400x400(benchmark):
    halo = MassModel([DPIE("halo1", -1.42, 0.55, 0.712182, 91.0, 28.6 * u.kpc, 1500 * u.kpc,
                           515.0)], 0.4)
    halo.deflection(X, Y, dls_ds=1.0)
    benchmark(lambda: halo.deflection(X, Y, dls_ds=1.0))


@pytest.mark.benchmark(group="log_prob-time_delay-a2744")
def test_image_plane_only(benchmark, a2744):
    m = Model(a2744.mass, [ImagePlane.for_cluster(a2744)], _priors(a2744))
    _run(benchmark, m, a2744)


@pytest.mark.benchmark(group="log_prob-time_delay-a2744")
def test_image_plane_and_time_delay(benchmark, a2744):
    m = Model(a2744.mass, [ImagePlane.for_cluster(a2744),
                           TimeDelay(a2744.images, _delays(a2744))], _priors(a2744))
    _run(benchmark, m, a2744)


@pytest.mark.benchmark(group="log_prob-time_delay-a2744")
def test_image_plane_and_time_delay_exact(benchmark, a2744):
    """The same with every fixed lens evaluated exactly at the predicted images."""
    m = Model(a2744.mass, [ImagePlane.for_cluster(a2744),
                           TimeDelay(a2744.images, _delays(a2744), taylor_radius=0.0)],
              _priors(a2744))
    _run(benchmark, m, a2744)


@pytest.mark.benchmark(group="log_prob-time_delay-a2744")
def test_image_plane_and_time_delay_observed(benchmark, a2744):
    m = Model(a2744.mass, [ImagePlane.for_cluster(a2744),
                           TimeDelay(a2744.images, _delays(a2744), positions="observed")],
              _priors(a2744))
    _run(benchmark, m, a2744)


@pytest.mark.benchmark(group="log_prob-time_delay-macs0138")
def test_macs0138_image_plane_only(benchmark, macs0138):
    m = Model(macs0138.mass, [ImagePlane.for_cluster(macs0138)], _priors_h0(macs0138))
    _run(benchmark, m, macs0138)


@pytest.mark.benchmark(group="log_prob-time_delay-macs0138")
def test_macs0138_image_plane_and_time_delay(benchmark, macs0138):
    m = Model(macs0138.mass, [ImagePlane.for_cluster(macs0138), TimeDelay.for_cluster(macs0138)],
              _priors_h0(macs0138))
    _run(benchmark, m, macs0138)


@pytest.mark.benchmark(group="log_prob-time_delay-macs0138-pixelated")
def test_macs0138_pixelated_only(benchmark, macs0138):
    """The per-call cost that sets the length of the pixelated fit of docs/time_delays.md."""
    m = Model(macs0138.mass, [Pixelated.for_cluster(macs0138)], _priors_h0(macs0138))
    _run(benchmark, m, macs0138)


@pytest.mark.benchmark(group="log_prob-time_delay-macs0138-pixelated")
def test_macs0138_pixelated_and_time_delay(benchmark, macs0138):
    m = Model(macs0138.mass, [Pixelated.for_cluster(macs0138), TimeDelay.for_cluster(macs0138)],
              _priors_h0(macs0138))
    _run(benchmark, m, macs0138)


@pytest.mark.benchmark(group="log_prob-time_delay-macs0138-pixelated")
def test_macs0138_pixelated_and_time_delay_marginal(benchmark, macs0138):
    """The pixelated fit's time-delay term as ``curling fit`` builds it: marginalised over the
    supernova's position (its own solves and the Hessian at the predicted images)."""
    m = Model(macs0138.mass, [Pixelated.for_cluster(macs0138),
                              TimeDelay.for_cluster(macs0138, source="marginal")],
              _priors_h0(macs0138))
    _run(benchmark, m, macs0138)
