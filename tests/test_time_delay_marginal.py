"""The time-delay likelihood marginalised over the source (``source="marginal"``).

Truth: a brute-force integral over the source position ``beta`` of the exact likelihood of the
delays and of the image positions, with the images of each ``beta`` solved by Newton's method in
this file (the mass model's deflection and Hessian), their Fermat potential from the mass
model's potential and ``D_dt`` from astropy. Against it, the analytic (linearised) marginal of the
likelihood: the log-likelihood itself, the mean and the width of the H0 posterior (H0 the only
free parameter, the mass model fixed).
"""
import math

import numpy as np
import pytest
from astropy import constants as const
from astropy import units as u

from curling.cosmology import Cosmology
from curling.data.images import Family, Images
from curling.data.time_delays import TimeDelays
from curling.likelihoods.image_plane import ImagePlane
from curling.likelihoods.source_plane import SourcePlane
from curling.likelihoods.time_delay import TimeDelay
from curling.mass.components import DPIE
from curling.mass.model import MassModel
from curling.model import Model
from curling.parameters import Uniform

Z_L, Z_S = 0.336, 1.95
RAD = math.pi / 648000.0
H0_TRUE = 70.39
#: a source with four bright images (three delays) and one with two (one delay)
SOURCES = {"quad": (1.2, -0.8), "double": (5.0, -3.0)}


@pytest.fixture(scope="module", params=sorted(SOURCES))
def toy(request):
    """An elliptical dPIE and a member, the exact images (|mu| > 0.2) of a point source, their
    positions with 0.1" Gaussian noise and the delays with 10-day noise (fixed seed)."""
    source = SOURCES[request.param]
    mass = MassModel([DPIE("halo", 0.0, 0.0, 0.3, 20.0, 3.0, 800.0, 1000.0),
                      DPIE("gal", 12.0, -4.0, 0.0, 0.0, 0.1, 20.0, 150.0)], Z_L,
                     Cosmology(h=H0_TRUE / 100.0))
    found = mass.images(*source, Z_S, domain=(-60.0, 60.0, -60.0, 60.0))
    keep = np.abs(found.mu) > 0.2
    x, y = found.x[keep], found.y[keep]
    assert x.size == (4 if request.param == "quad" else 2)
    true = mass.time_delays((x, y), Z_S, beta=source)
    rng = np.random.default_rng(11)
    sig, sig_t = 0.1, 10.0
    exact = Images([Family("SN", Z_S, x, y, sig)])
    noisy = Images([Family("SN", Z_S, x + sig * rng.normal(size=x.size),
                           y + sig * rng.normal(size=x.size), sig)])
    ids = exact.families[0].ids
    delays = TimeDelays(ids[1:], true[1:] + sig_t * rng.normal(size=x.size - 1), sig_t,
                        reference=ids[0])
    clean = TimeDelays(ids[1:], true[1:], sig_t, reference=ids[0])
    return mass, exact, noisy, delays, clean, request.param


def _days_per_arcsec2(mass, h0):
    """D_dt / c in days per arcsec^2 at H0 (astropy's distances at the fiducial H0; D_dt goes
    as 1/H0 at fixed Omega_m)."""
    a = mass.cosmology.to_astropy()
    d = ((1 + Z_L) * a.angular_diameter_distance(Z_L) * a.angular_diameter_distance(Z_S)
         / a.angular_diameter_distance(Z_L, Z_S))
    return (d / const.c).to_value(u.day) * RAD ** 2 * a.H0.to_value(u.km / u.s / u.Mpc) / h0


def _solve(mass, x0, y0, bx, by):
    """Images of the sources (bx, by) (arrays (m,)) by Newton's method from the observed images
    (x0, y0) (n,): arrays (m, n)."""
    x = np.broadcast_to(x0, (bx.size, x0.size)).copy()
    y = np.broadcast_to(y0, (bx.size, x0.size)).copy()
    for _ in range(30):
        ax, ay = mass.deflection(x, y, Z_S)
        hxx, hxy, hyy = mass.hessian(x, y, Z_S)
        rx = bx[:, None] - (x - ax)
        ry = by[:, None] - (y - ay)
        a11, a22, a12 = 1.0 - hxx, 1.0 - hyy, -hxy
        det = a11 * a22 - a12 * a12
        x += (a22 * rx - a12 * ry) / det
        y += (a11 * ry - a12 * rx) / det
    ax, ay = mass.deflection(x, y, Z_S)
    res = np.hypot(bx[:, None] - (x - ax), by[:, None] - (y - ay))
    assert res.max() < 1e-9
    return x, y


def _brute_force(mass, images, delays, h0s, half, n=121, centre=None):
    """ln of the integral over beta (uniform, per arcsec^2) of the exact likelihood of the delays
    and of the positions, for each H0 of ``h0s``, on an n x n grid of half-width ``half``
    (arcsec) about ``centre``; also the integrand's largest value on the grid's edge relative to
    its peak, the posterior mean of beta and the larger of its two standard deviations."""
    fam = images.families[0]
    x0, y0, sig = fam.x, fam.y, fam.sigma
    if centre is None:
        bx0, by0 = mass.ray_trace(x0, y0, Z_S)
        centre = (bx0.mean(), by0.mean())
    gx = centre[0] + np.linspace(-half, half, n)
    gy = centre[1] + np.linspace(-half, half, n)
    bx, by = (v.ravel() for v in np.meshgrid(gx, gy, indexing="ij"))
    x, y = _solve(mass, x0, y0, bx, by)
    c2_pos = np.sum(((x - x0) ** 2 + (y - y0) ** 2) / sig ** 2, axis=1)
    tau = 0.5 * ((x - bx[:, None]) ** 2 + (y - by[:, None]) ** 2) - mass.potential(x, y, Z_S)
    k = {i: j for j, i in enumerate(fam.ids)}
    idx = np.array([k[i] for i in delays.ids])
    dtau = tau[:, idx] - tau[:, [k[delays.reference]]]
    norm = (np.sum(np.log(2.0 * math.pi * sig ** 2)) + delays.log_norm)
    out, edge, lws = [], 0.0, []
    step = (gx[1] - gx[0]) * (gy[1] - gy[0])
    for h0 in h0s:
        c2 = c2_pos + np.sum(((_days_per_arcsec2(mass, h0) * dtau - delays.delays)
                              / delays.sigma) ** 2, axis=1)
        lw = -0.5 * c2
        top = lw.max()
        w = np.exp(lw - top).reshape(n, n)
        edge = max(edge, w[0].max(), w[-1].max(), w[:, 0].max(), w[:, -1].max())
        out.append(top + math.log(np.sum(w) * step) - norm)
        lws.append(lw)
    lws = np.array(lws)
    post = np.exp(lws - lws.max()).sum(axis=0)
    post /= post.sum()
    mx, my = float(post @ bx), float(post @ by)
    sd = math.sqrt(max(post @ (bx - mx) ** 2, post @ (by - my) ** 2))
    return np.array(out), edge, (mx, my), sd


def _moments(h0s, ll):
    p = np.exp(ll - ll.max())
    p /= p.sum()
    mean = float(p @ h0s)
    return mean, float(np.sqrt(p @ (h0s - mean) ** 2))


def test_marginal_matches_brute_force_integral_over_the_source(toy):
    """The analytic marginal log-likelihood equals the brute-force integral over beta (exact
    image solves) to 0.01 + 2 % of its drop from the peak within 3 sd of the H0 posterior, the H0
    posterior's mean agrees to 5 % of its width and the width to 2 %, and the positional error widens the
    posterior of the barycentre variant."""
    mass, _, noisy, delays, _, kind = toy
    free = {"cosmology.h0": Uniform(40.0, 100.0)}
    marg = Model(mass, [TimeDelay(noisy, delays, source="marginal")], free)
    bary = Model(mass, [TimeDelay(noisy, delays)], free)
    coarse = np.linspace(60.0, 80.0, 401)
    m0, s0 = _moments(coarse, np.array([marg.log_likelihood([h]) for h in coarse]))
    h0s = np.linspace(m0 - 6 * s0, m0 + 6 * s0, 81)
    ll = np.array([marg.log_likelihood([h]) for h in h0s])
    # the grid over beta: wide (0.3"), then +-10 sd about the posterior of beta
    _, _, centre, sd_beta = _brute_force(mass, noisy, delays, h0s[::8], 0.3, n=81)
    bf, edge, _, _ = _brute_force(mass, noisy, delays, h0s, 10.0 * sd_beta, n=121,
                              centre=centre)
    assert edge < 1e-8  # the grid holds the whole integrand
    mean, sd = _moments(h0s, ll)
    mean_bf, sd_bf = _moments(h0s, bf)
    print(f"H0 marginal: analytic {mean:.4f} +- {sd:.4f}, brute force {mean_bf:.4f} +- "
          f"{sd_bf:.4f}")
    assert abs(mean - mean_bf) < 0.05 * sd_bf
    assert sd == pytest.approx(sd_bf, rel=0.02)
    # the normalisation too (ln 2 pi - ln det F / 2); the linearisation's error grows away
    # from the peak
    core, inside = (np.abs(h0s - mean_bf) < k * sd_bf for k in (1, 3))
    print(f"|lnL - brute force| <= {np.max(np.abs(ll - bf)[core]):.4f} within 1 sd, "
          f"{np.max(np.abs(ll - bf)[inside]):.4f} within 3 sd")
    err = np.abs(ll - bf)[inside]
    assert np.all(err <= 0.01 + 0.02 * (bf.max() - bf)[inside])
    # the barycentre variant ignores the positional error: narrower (with one delay, the
    # positions alone locate the source)
    _, sd_bary = _moments(h0s, np.array([bary.log_likelihood([h]) for h in h0s]))
    print(f"barycentre: +- {sd_bary:.4f}")
    assert sd > (1.3 if kind == "double" else 1.0) * sd_bary


def test_marginal_peaks_at_the_input_h0_without_noise(toy):
    mass, exact, _, _, clean, _ = toy
    model = Model(mass, [TimeDelay(exact, clean, source="marginal")],
                  {"cosmology.h0": Uniform(40.0, 100.0)})
    grid = np.linspace(67.0, 74.0, 7001)
    ll = np.array([model.log_likelihood([h]) for h in grid])
    _, sd = _moments(grid, ll)
    # the residuals vanish at the input H0; ln det F (the Gaussian integral over beta) varies
    # with H0 through the delays' derivatives (D_dt ~ 1/H0), by far less than the width
    assert abs(grid[np.argmax(ll)] - H0_TRUE) <= max(0.01 * sd, 1e-3)
    td = model.likelihoods[0]
    from curling.likelihoods.base import State
    params = {"cosmology.h0": H0_TRUE}
    st = State(params, model._dls_fixed, model.fast.packs(params), model.fast)
    # exact images: the barycentre is the source and no offset is needed
    np.testing.assert_allclose(td.source_offsets(st), 0.0, atol=1e-8)


def test_marginal_options_and_double_counting(toy):
    mass, _, noisy, delays, _, kind = toy
    free = {"cosmology.h0": Uniform(40.0, 100.0)}
    with pytest.raises(ValueError, match="source must be one of"):
        TimeDelay(noisy, delays, source="free")
    with pytest.raises(ValueError, match="source must be one of"):
        TimeDelay(noisy, delays, source=None)
    with pytest.raises(ValueError, match="positions='predicted'"):
        TimeDelay(noisy, delays, source="marginal", positions="observed")
    for other in (ImagePlane(noisy), SourcePlane(noisy),
                  TimeDelay(noisy, delays, source="marginal")):
        with pytest.raises(ValueError, match="counted twice"):
            Model(mass, [other, TimeDelay(noisy, delays, source="marginal")], free)
    with pytest.raises(ValueError, match="counted twice"):
        Model(mass, [TimeDelay(noisy, delays, source="marginal"), ImagePlane(noisy)], free)
    # the barycentre variant and another family's positions are fine
    Model(mass, [ImagePlane(noisy), TimeDelay(noisy, delays)], free)
    with pytest.raises(ValueError, match="source_offsets needs"):
        td = Model(mass, [TimeDelay(noisy, delays)], free).likelihoods[0]
        td.source_offsets(None)


def test_fit_defaults_marginal_without_a_point_image_term():
    """``curling fit``: the time-delay likelihood marginalises over its source unless another
    likelihood of the fit is one of point images."""
    from curling import plugins
    from curling.runs import fit_defaults
    pix, ip, td = (plugins.likelihood_class(n) for n in ("pixelated", "image_plane",
                                                         "time_delay"))
    assert fit_defaults([pix, td]) == [{}, {"source": "marginal"}]
    assert fit_defaults([td]) == [{"source": "marginal"}]
    assert fit_defaults([ip, td]) == [{}, {}]


@pytest.mark.slow
def test_curling_fit_model_of_pixelated_and_time_delay_marginalises(tmp_path):
    """``curling fit DIR --likelihood pixelated --likelihood time_delay`` builds the marginal
    time-delay term; next to image_plane the barycentre one; an explicit option wins."""
    from curling import clusters
    from curling.runs import build_model
    clusters.load("macs0138", 0).save(tmp_path)
    model, _ = build_model(tmp_path, ["pixelated", "time_delay"])
    assert model.likelihoods[1].source == "marginal"
    assert "cosmology.h0" in model.param_names
    model, _ = build_model(tmp_path, ["image_plane", "time_delay"])
    assert model.likelihoods[1].source == "barycentre"
    model, _ = build_model(tmp_path, ["pixelated", "time_delay"],
                           likelihood_options={"source": "barycentre"})
    assert model.likelihoods[1].source == "barycentre"
