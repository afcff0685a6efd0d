"""Tests of curling.analysis and curling.figures against independent truths.

The truths are closed forms computed here from astropy's constants and cosmology (circular dPIE
enclosed masses, SIS magnifications, images and HFF maps), hand-built Results of known samples,
hand-built magnification maps with known bin contents, and analytic Gaussian products.
"""
import math
import os

import numpy as np
import pytest
from astropy import constants as const
from astropy import units as u
from astropy.cosmology import FlatLambdaCDM, FlatwCDM

from curling import DPIE, MassModel, Model, Results, Uniform
from curling import analysis as A
from curling import figures as F
from curling.data.images import Family, Images
from curling.maps import Grid

Z_L = 0.3
C_KMS = const.c.to_value(u.km / u.s)
RAD_ARCSEC = 180.0 * 3600.0 / math.pi
ASTROPY = FlatLambdaCDM(H0=70.0, Om0=0.3, Tcmb0=0.0)
GRID = Grid(20.0, 0.5)  # 40 x 40 pixels, no pixel centre at the origin


# ------------------------------------------------------------------------------------------
# independent closed forms
# ------------------------------------------------------------------------------------------
def theta_e1(sigma):
    """SIS Einstein radius (arcsec) at D_ls/D_s = 1: 6 pi (sigma/c)^2 in radians."""
    return 6.0 * math.pi * (sigma / C_KMS) ** 2 * RAD_ARCSEC


def dls_ds(z_s, om=0.3, w=-1.0):
    c = FlatwCDM(H0=70.0, Om0=om, w0=w, Tcmb0=0.0)
    return float(c.angular_diameter_distance(Z_L, z_s) / c.angular_diameter_distance(z_s))


def mass_circular_dpie(sigma, a, s, R):
    """M(<R) (M_sun) of a circular dPIE (a, s, R in arcsec): (3 pi / 2) sigma^2 D_l / G
    s/(s - a) [(sqrt(a^2 + R^2) - a) - (sqrt(s^2 + R^2) - s)] with the bracket in radians."""
    R = np.asarray(R, float)
    bracket = ((np.sqrt(a ** 2 + R ** 2) - a) - (np.sqrt(s ** 2 + R ** 2) - s)) / RAD_ARCSEC
    d_l = ASTROPY.angular_diameter_distance(Z_L)
    sig = sigma * u.km / u.s
    m = 1.5 * math.pi * sig ** 2 * d_l / const.G * s / (s - a) * bracket
    return m.to_value(u.M_sun)


# ------------------------------------------------------------------------------------------
# tiny models and hand-built results
# ------------------------------------------------------------------------------------------
CATALOGUE = Images([Family("1", 2.0, [6.0, -5.0], [0.5, -0.3])])


def circular_mass(sigma1=800.0, sigma2=300.0):
    """Two circular dPIEs at the origin (arcsec radii)."""
    return MassModel([DPIE("halo1", 0.0, 0.0, 0.0, 0.0, 1.0, 60.0, sigma1),
                      DPIE("halo2", 0.0, 0.0, 0.0, 0.0, 0.3, 8.0, sigma2)], Z_L)


def sis_mass(sigma=600.0):
    return MassModel([DPIE.sie("halo1", 0.0, 0.0, 0.0, 0.0, sigma)], Z_L)


def make_model(mass, free):
    return Model(mass, ("image_plane", {"images": CATALOGUE}), free)


def hand_results(names, samples):
    samples = np.asarray(samples, float)
    n = samples.shape[0]
    return Results(tuple(names), samples, np.zeros(n), -np.arange(n, dtype=float))


SIGMAS = np.array([650.0, 700.0, 760.0, 800.0, 830.0, 900.0, 990.0])
COSMO_FREE = {"cosmology.omega_m": Uniform(0.05, 1.0), "cosmology.w": Uniform(-2.0, -0.3)}


# ------------------------------------------------------------------------------------------
# mass profiles
# ------------------------------------------------------------------------------------------
def test_mass_profile_bands_match_analytic_quantiles():
    model = make_model(circular_mass(), {"halo1.sigma": Uniform(200.0, 1500.0)})
    res = hand_results(["halo1.sigma"], SIGMAS[:, None])
    R = np.array([0.5, 2.0, 7.0, 20.0, 45.0])
    # all samples drawn (without replacement): the bands are quantiles over the 7 profiles
    prof = A.mass_profile(model, res, R, n_draws=len(SIGMAS), seed=3, truth=circular_mass())
    exact = np.array([mass_circular_dpie(s, 1.0, 60.0, R) + mass_circular_dpie(300.0, 0.3, 8.0, R)
                      for s in SIGMAS])
    for key, q in (("median", 0.5), ("p16", 0.16), ("p84", 0.84), ("p2.5", 0.025),
                   ("p97.5", 0.975)):
        np.testing.assert_allclose(prof[key], np.quantile(exact, q, axis=0), rtol=1e-5)
    np.testing.assert_allclose(np.sort(prof["draws"], axis=0), np.sort(exact, axis=0), rtol=1e-5)
    np.testing.assert_allclose(prof["truth"], mass_circular_dpie(800.0, 1.0, 60.0, R)
                               + mass_circular_dpie(300.0, 0.3, 8.0, R), rtol=1e-5)
    # best = the maximum-likelihood sample (log_likelihood = -index: the first one)
    np.testing.assert_allclose(prof["best"], exact[0], rtol=1e-5)
    assert prof["free_components"] == ("halo1",) and prof["n_draws"] == 7
    kpc_per_arcsec = ASTROPY.kpc_proper_per_arcmin(Z_L).to_value(u.kpc / u.arcmin) / 60.0
    np.testing.assert_allclose(prof["radii_kpc"], R * kpc_per_arcsec, rtol=1e-6)


def test_mass_profile_without_free_mass_is_the_truth_with_zero_width():
    mass = circular_mass()
    model = make_model(mass, COSMO_FREE)
    rng = np.random.default_rng(0)
    res = hand_results(list(COSMO_FREE), np.column_stack([rng.uniform(0.1, 0.9, 50),
                                                         rng.uniform(-1.8, -0.5, 50)]))
    R = np.array([1.0, 10.0, 30.0])
    prof = A.mass_profile(model, res, R, n_draws=20, truth=mass)
    exact = mass_circular_dpie(800.0, 1.0, 60.0, R) + mass_circular_dpie(300.0, 0.3, 8.0, R)
    for key in ("median", "p16", "p84", "p2.5", "p97.5", "best", "truth"):
        np.testing.assert_allclose(prof[key], exact, rtol=1e-5)
    assert np.ptp(prof["draws"], axis=0).max() == 0.0
    assert prof["free_components"] == ()


def test_mass_profile_split_equals_the_full_model_off_centre():
    # an elliptical fixed halo off the centre: the profile of each draw is that of the whole
    # model at the draw's parameters (the fixed part is not re-evaluated per draw)
    mass = MassModel([DPIE("halo1", 0.0, 0.0, 0.3, 20.0, 1.0, 60.0, 800.0),
                      DPIE("halo2", 6.0, -3.0, 0.5, 70.0, 0.3, 8.0, 300.0)], Z_L)
    free = {"halo1.x": Uniform(-3, 3), "halo1.sigma": Uniform(200, 1500),
            "cosmology.w": Uniform(-2, -0.3)}
    model = make_model(mass, free)
    samples = np.array([[0.5, 700.0, -1.2], [-1.0, 850.0, -0.8], [2.0, 990.0, -1.0]])
    res = hand_results(list(free), samples)
    R = np.array([3.0, 9.0, 25.0])
    prof = A.mass_profile(model, res, R, n_draws=3, seed=1, rtol=1e-9)
    from curling.maps import enclosed_mass
    direct = np.array([enclosed_mass(model.mass_at(t)[0], R, rtol=1e-9) for t in samples])
    order = lambda m: m[np.argsort(m[:, 0])]  # noqa: E731
    np.testing.assert_allclose(order(prof["draws"]), order(direct), rtol=1e-7)


def test_mass_profile_bad_input_names_the_argument():
    model = make_model(circular_mass(), {"halo1.sigma": Uniform(200.0, 1500.0)})
    res = hand_results(["halo1.sigma"], SIGMAS[:, None])
    with pytest.raises(ValueError, match="radii"):
        A.mass_profile(model, res, [1.0, -2.0])
    with pytest.raises(ValueError, match="n_draws"):
        A.mass_profile(model, res, [1.0], n_draws=0)
    with pytest.raises(ValueError, match="halo1.sigma"):
        A.mass_profile(model, hand_results(["halo1.x"], [[0.0]]), [1.0])


# ------------------------------------------------------------------------------------------
# magnification
# ------------------------------------------------------------------------------------------
def test_magnification_map_uses_the_model_cosmology():
    model = make_model(sis_mass(), {"halo1.sigma": Uniform(200, 1500), **COSMO_FREE})
    theta = [550.0, 0.5, -0.8]
    mu = A.magnification_map(model, theta, GRID, z_s=10.0)
    r = np.hypot(GRID.x, GRID.y)
    te = theta_e1(550.0) * dls_ds(10.0, 0.5, -0.8)
    np.testing.assert_allclose(mu, np.abs(1.0 / (1.0 - te / r)), rtol=1e-7)
    signed = A.magnification_map(model, dict(zip(model.param_names, theta)), GRID, 10.0,
                                 signed=True)
    assert (signed < 0).any() and np.allclose(np.abs(signed), mu)
    # a MassModel: its fiducial cosmology
    mu_true = A.magnification_map(sis_mass(550.0), grid=GRID, z_s=10.0)
    np.testing.assert_allclose(mu_true, np.abs(1.0 / (1.0 - theta_e1(550.0) * dls_ds(10.0) / r)),
                               rtol=1e-7)
    with pytest.raises(ValueError, match="theta"):
        A.magnification_map(model, None, GRID)
    with pytest.raises(ValueError, match="z_s"):
        A.magnification_map(sis_mass(), grid=GRID, z_s=0.2)
    assert A.DEFAULT_GRID.shape == (400, 400) and A.DEFAULT_GRID.pixel_scale == 0.18


def test_identical_maps_have_no_error_and_no_bias():
    mu = np.abs(1.0 / (1.0 - 5.0 / np.hypot(GRID.x, GRID.y)))
    assert np.all(A.relative_error_map(mu, mu) == 0.0)
    assert A.area_vs_delta_mu(mu, mu, GRID, [0.0, 1e-6])["area"].tolist() == [0.0, 0.0]
    bias = A.magnification_bias(mu, -mu, at=(1.0, 10.0))
    assert bias == {1.0: 0.0, 10.0: 0.0} or all(v == 0.0 for v in bias.values())
    t = A.conditional_median(mu, mu)
    ok = t["n_pixels"] > 0
    assert np.all(np.asarray(t["rel_bias"])[ok] == 0.0)


def test_relative_error_and_area_on_known_maps():
    g = Grid.from_shape(5, 4, 0.5)  # 20 pixels of 0.25 arcsec^2
    fid = np.full(g.shape, 4.0)
    best = fid + np.arange(20.0).reshape(g.shape)  # delta mu = 0 .. 19
    rel = A.relative_error_map(best, fid)
    np.testing.assert_allclose(rel, np.arange(20.0).reshape(g.shape) / 4.0)
    tab = A.area_vs_delta_mu(best, fid, g, thresholds=[0.0, 0.5, 9.0, 18.5, 19.0])
    np.testing.assert_allclose(tab["area"], np.array([19, 19, 10, 1, 0]) * 0.25)
    assert tab["n_pixels"].tolist() == [19, 19, 10, 1, 0] and str(tab["area"].unit) == "arcsec2"
    both_inf = np.array([[np.inf, 2.0]])
    assert np.isnan(A.relative_error_map(both_inf, both_inf)[0, 0])
    with pytest.raises(ValueError, match="mu_best"):
        A.relative_error_map(best, fid[:2])
    with pytest.raises(ValueError, match="thresholds"):
        A.area_vs_delta_mu(best, fid, g, thresholds=[-1.0])


def test_conditional_median_bins_and_bias():
    ks = [k for k in range(0, 31) if k != 25]
    centres = 10.0 ** (np.array(ks) / 10.0)
    # per bin: the centre, a value just inside each edge of [10^(k/10 - 0.05), 10^(k/10 + 0.05))
    fid = np.concatenate([centres, centres * 10 ** -0.0499, centres * 10 ** 0.0499])
    best = 1.5 * fid
    best[: len(ks)] *= -1  # signed maps: |mu| is used
    t = A.conditional_median(best, fid, k_min=0, k_max=31)
    assert len(t) == 32 and t["k"].tolist() == list(range(32))
    np.testing.assert_allclose(t["mu_center"], 10.0 ** (np.arange(32) / 10.0))
    np.testing.assert_allclose(t["mu_lo"], 10.0 ** (np.arange(32) / 10.0 - 0.05))
    full = np.isin(np.arange(32), ks)
    assert t["n_pixels"][full].tolist() == [3] * len(ks)
    assert t["n_pixels"][~full].tolist() == [0, 0]  # k = 25 and 31
    np.testing.assert_allclose(np.asarray(t["median_fid"])[full], centres)
    np.testing.assert_allclose(np.asarray(t["median_best"])[full], 1.5 * centres)
    np.testing.assert_allclose(np.asarray(t["rel_bias"])[full], 0.5)
    assert np.all(np.isnan(np.asarray(t["median_best"])[~full]))
    bias = A.magnification_bias(best, fid, at=(10.0, 1000.0, 10 ** 2.5))
    np.testing.assert_allclose([bias[10.0], bias[1000.0]], [0.5, 0.5])
    assert np.isnan(bias[10 ** 2.5])  # the k = 25 bin is empty
    # every pixel in [10^-0.05, 10^3.25) lies in exactly one bin, also on and near the edges
    edges = 10.0 ** (np.arange(0, 33) / 10.0 - 0.05)
    vals = np.concatenate([edges, np.nextafter(edges, 0), np.nextafter(edges, np.inf),
                           np.random.default_rng(0).uniform(1.0, 1500.0, 500)])
    vals = vals[(vals >= edges[0]) & (vals < 10 ** 3.25)]
    assert A.conditional_median(vals, vals)["n_pixels"].sum() == vals.size
    with pytest.raises(ValueError, match="at"):
        A.magnification_bias(best, fid, at=(0.0,))
    with pytest.raises(ValueError, match="width"):
        A.conditional_median(best, fid, width=0.0)


# ------------------------------------------------------------------------------------------
# cosmology
# ------------------------------------------------------------------------------------------
def gaussian_pdf(mean, cov, xe, ye):
    x = 0.5 * (xe[1:] + xe[:-1])
    y = 0.5 * (ye[1:] + ye[:-1])
    gx, gy = np.meshgrid(x, y)
    d = np.stack([gx - mean[0], gy - mean[1]], axis=-1)
    icov = np.linalg.inv(cov)
    return A.PDF2D(xe, ye, np.exp(-0.5 * np.einsum("...i,ij,...j", d, icov, d)))


def test_stacked_gaussians_have_the_analytic_mean_and_covariance():
    xe = np.linspace(-1.0, 2.0, 601)
    ye = np.linspace(-3.0, 1.0, 801)
    m1, c1 = np.array([0.3, -1.0]), np.array([[0.04, 0.02], [0.02, 0.09]])
    m2, c2 = np.array([0.5, -0.6]), np.array([[0.09, -0.03], [-0.03, 0.16]])
    stacked = A.stack_pdfs([gaussian_pdf(m1, c1, xe, ye), gaussian_pdf(m2, c2, xe, ye)])
    p1, p2 = np.linalg.inv(c1), np.linalg.inv(c2)
    cov = np.linalg.inv(p1 + p2)
    mean = cov @ (p1 @ m1 + p2 @ m2)
    s = A.pdf_summary(stacked)
    ox, oy = stacked.names
    np.testing.assert_allclose([s[ox]["mean"], s[oy]["mean"]], mean, atol=1e-6)
    np.testing.assert_allclose(s["cov"], cov, rtol=1e-3, atol=1e-7)
    np.testing.assert_allclose(s["corr"], cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1]),
                               rtol=1e-3)
    for k, name in enumerate((ox, oy)):
        sd = math.sqrt(cov[k, k])
        np.testing.assert_allclose(s[name]["std"], sd, rtol=1e-3)
        np.testing.assert_allclose(s[name]["median"], mean[k], atol=2e-4)
        # the 16th/84th percentiles of a Gaussian are mean -/+ 0.99446 sigma
        np.testing.assert_allclose([s[name]["p16"], s[name]["p84"]],
                                   mean[k] + np.array([-1, 1]) * 0.994458 * sd, atol=5e-4)
    assert abs(np.sum(stacked.probabilities()) - 1.0) < 1e-12


def test_stack_pdfs_checks_grids():
    a = gaussian_pdf([0.3, -1.0], np.eye(2) * 0.01, np.linspace(0, 1, 11), np.linspace(-2, 0, 11))
    b = gaussian_pdf([0.3, -1.0], np.eye(2) * 0.01, np.linspace(0, 1, 21), np.linspace(-2, 0, 11))
    with pytest.raises(ValueError, match="grid"):
        A.stack_pdfs([a, b])
    with pytest.raises(ValueError, match="empty"):
        A.stack_pdfs([])
    with pytest.raises(ValueError, match="density"):
        A.PDF2D([0, 1], [0, 1], [[1.0, 2.0]])


def test_cosmology_pdf_histogram_weights_and_smoothing():
    # two groups of samples with weights 0.8 and 0.2: the histogram holds exactly that
    om = np.array([0.21, 0.23, 0.61, 0.63])
    w = np.array([-1.11, -1.13, -0.51, -0.53])
    res = Results(("cosmology.omega_m", "cosmology.w"), np.column_stack([om, w]), np.zeros(4),
                  np.zeros(4), weights=[0.4, 0.4, 0.1, 0.1])
    pdf = A.cosmology_pdf(res)
    assert pdf.density.shape == (85, 95)
    prob = pdf.probabilities()
    low = (pdf.x < 0.4)[None, :] & np.ones((85, 1), bool)
    np.testing.assert_allclose([prob[low].sum(), prob[~low].sum()], [0.8, 0.2], rtol=1e-12)
    # Gaussian smoothing adds its variance and keeps the mean (far from the grid edges)
    rng = np.random.default_rng(4)
    s = np.column_stack([rng.normal(0.45, 0.03, 20000), rng.normal(-1.1, 0.08, 20000)])
    res = hand_results(["cosmology.omega_m", "cosmology.w"], s)
    hist = A.pdf_summary(A.cosmology_pdf(res))
    smooth = A.pdf_summary(A.cosmology_pdf(res, smooth=(0.02, 0.05)))
    for name, sm in (("cosmology.omega_m", 0.02), ("cosmology.w", 0.05)):
        np.testing.assert_allclose(smooth[name]["mean"], hist[name]["mean"], atol=1e-6)
        np.testing.assert_allclose(smooth[name]["std"] ** 2, hist[name]["std"] ** 2 + sm ** 2,
                                   rtol=1e-3)
    # the histogram and KDE means agree with the samples' (to the binning)
    kde = A.pdf_summary(A.cosmology_pdf(hand_results(res.param_names, s[:3000]), method="kde"))
    for k, name in enumerate(("cosmology.omega_m", "cosmology.w")):
        assert abs(hist[name]["mean"] - s[:, k].mean()) < 2e-3
        assert abs(kde[name]["mean"] - s[:3000, k].mean()) < 2e-3
    with pytest.raises(ValueError, match="bins"):
        A.cosmology_pdf(res, bins=([0.3, 0.2], [0, 1]))
    with pytest.raises(ValueError, match="method"):
        A.cosmology_pdf(res, method="spline")
    with pytest.raises(ValueError, match="cosmology.w"):
        A.cosmology_pdf(hand_results(["cosmology.omega_m"], [[0.3]]))


# ------------------------------------------------------------------------------------------
# modellers' products
# ------------------------------------------------------------------------------------------
def test_image_residuals_of_a_singular_isothermal_sphere():
    # SIS: images of a source at (b, 0) at b +- theta_E; moving image a outwards by d moves the
    # barycentre source by d/2, so both residuals are d/2 and the rms is d/2
    sigma, z, b, d = 600.0, 2.0, 1.0, 0.2
    te = theta_e1(sigma) * dls_ds(z)
    obs = Images([Family("1", z, [b + te + d, b - te], [0.0, 0.0], 0.05)])
    tab = A.image_residuals(sis_mass(sigma), None, obs, domain=(-20, 20, -20, 20))
    assert tab["id"].tolist() == ["1a", "1b"] and tab["family"].tolist() == ["1", "1"]
    bp = b + d / 2
    np.testing.assert_allclose(tab["x_pred"], [bp + te, bp - te], atol=1e-7)
    np.testing.assert_allclose(tab["y_pred"], [0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(tab["dx"], [-d / 2, d / 2], atol=1e-7)
    np.testing.assert_allclose(tab["residual"], [d / 2, d / 2], atol=1e-7)
    np.testing.assert_allclose(tab["mu_pred"], [(bp + te) / bp, (te - bp) / -bp], rtol=1e-6)
    np.testing.assert_allclose(tab.meta["rms"], d / 2, atol=1e-7)
    np.testing.assert_allclose(tab.meta["chi2"], 2 * (d / 2 / 0.05) ** 2, rtol=1e-5)
    assert tab.meta["n_unpaired"] == 0
    # the same through a Model at theta
    model = make_model(sis_mass(300.0), {"halo1.sigma": Uniform(200, 1500)})
    tab2 = A.image_residuals(model, [sigma], obs, domain=(-20, 20, -20, 20))
    np.testing.assert_allclose(tab2["residual"], [d / 2, d / 2], atol=1e-7)
    with pytest.raises(ValueError, match="theta"):
        A.image_residuals(sis_mass(), [600.0], obs)


def test_uncertainty_maps_without_free_mass_are_the_truth():
    mass = sis_mass(500.0)
    model = make_model(mass, COSMO_FREE)
    res = hand_results(list(COSMO_FREE), np.tile([0.3, -1.0], (10, 1)))
    out = A.uncertainty_maps(model, res, GRID, z_s=10.0, n_draws=5)
    r = np.hypot(GRID.x, GRID.y)
    te = theta_e1(500.0) * dls_ds(10.0)
    for q in ("median", "p16", "p84"):
        np.testing.assert_allclose(out[f"kappa_{q}"], te / (2 * r), rtol=1e-6)
        np.testing.assert_allclose(out[f"mu_{q}"], np.abs(1 / (1 - te / r)), rtol=1e-5)
    assert out["n_draws"] == 5 and out["grid"] == GRID


def test_uncertainty_maps_and_magnification_at_quantiles():
    # kappa of an SIS is proportional to sigma^2: the percentiles are those of the 7 samples
    model = make_model(sis_mass(), {"halo1.sigma": Uniform(200, 1500)})
    res = hand_results(["halo1.sigma"], SIGMAS[:, None] * 0.6)
    out = A.uncertainty_maps(model, res, Grid(4.0, 1.0), z_s=3.0, n_draws=7)
    g = Grid(4.0, 1.0)
    r = np.hypot(g.x, g.y)
    te = np.array([theta_e1(s) for s in SIGMAS * 0.6]) * dls_ds(3.0)
    kap = te[:, None, None] / (2 * r)
    mu = np.abs(1.0 / (1.0 - te[:, None, None] / r))
    for q, v in (("median", 0.5), ("p16", 0.16), ("p84", 0.84)):
        np.testing.assert_allclose(out[f"kappa_{q}"], np.quantile(kap, v, axis=0), rtol=1e-6)
        np.testing.assert_allclose(out[f"mu_{q}"], np.quantile(mu, v, axis=0), rtol=1e-5)
    x, y = np.array([3.0, -7.5]), np.array([4.0, 0.0])
    at = A.magnification_at(model, res, x, y, 3.0, n_draws=7)
    rr = np.hypot(x, y)
    mu_pts = np.abs(1.0 / (1.0 - te[:, None] / rr))
    for q, v in (("median", 0.5), ("p16", 0.16), ("p84", 0.84)):
        np.testing.assert_allclose(at[q], np.quantile(mu_pts, v, axis=0), rtol=1e-9)
    with pytest.raises(ValueError, match="x has shape"):
        A.magnification_at(model, res, [1.0, 2.0], [1.0], 3.0)


def test_hff_products_are_the_analytic_sis_maps(tmp_path):
    from curling.io import read_fits_map
    model = make_model(sis_mass(300.0), {"halo1.sigma": Uniform(200, 1500)})
    paths = A.hff_products(model, [700.0], GRID, tmp_path / "sis", ra=64.0, dec=-24.0)
    assert set(paths) == {"kappa", "gamma", "alpha_x", "alpha_y"}
    assert all(p.name == f"sis_{k}.fits" and p.exists() for k, p in paths.items())
    r = np.hypot(GRID.x, GRID.y)
    te = theta_e1(700.0)  # D_ls/D_s = 1
    truth = {"kappa": te / (2 * r), "gamma": te / (2 * r), "alpha_x": te * GRID.x / r,
             "alpha_y": te * GRID.y / r}
    for k, p in paths.items():
        m = read_fits_map(p)
        np.testing.assert_allclose(m.data, truth[k], rtol=1e-9)
        assert m.header["DLSDS"] == 1.0
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


# ------------------------------------------------------------------------------------------
# figures (smoke tests: each writes a PNG)
# ------------------------------------------------------------------------------------------
PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == PNG


@pytest.fixture(scope="module")
def two_runs():
    rng = np.random.default_rng(2)
    names = ["halo1.sigma", "cosmology.omega_m", "cosmology.w"]
    a = hand_results(names, rng.normal([800, 0.3, -1], [20, 0.05, 0.1], (800, 3)))
    b = hand_results(names, rng.normal([805, 0.31, -1], [10, 0.03, 0.06], (800, 3)))
    return a, b


@pytest.mark.parametrize("use_corner", [None, False])
def test_corner_compare_writes_png(tmp_path, two_runs, use_corner):
    a, b = two_runs
    p = F.corner_compare(a, b, ("point", "pixelated"),
                         {"halo1.sigma": 800, "cosmology.omega_m": 0.3, "cosmology.w": -1},
                         tmp_path / "c.png", use_corner=use_corner)
    assert p == tmp_path / "c.png" and _is_png(p)
    with pytest.raises(ValueError, match="params"):
        F.corner_compare(a, b, path=tmp_path / "x.png", params=["halo2.x"])


def test_figure_functions_write_pngs(tmp_path, two_runs):
    model = make_model(circular_mass(), {"halo1.sigma": Uniform(200.0, 1500.0)})
    res = hand_results(["halo1.sigma"], SIGMAS[:, None])
    prof = A.mass_profile(model, res, np.geomspace(0.5, 40, 8), n_draws=7, truth=circular_mass())
    assert _is_png(F.plot_mass_profile(prof, tmp_path / "m.png"))
    assert _is_png(F.plot_mass_profile({"point": prof, "pixelated": prof}, tmp_path / "m2.png",
                                       kpc=True))
    fid = A.magnification_map(sis_mass(500.0), grid=GRID)
    best = A.magnification_map(sis_mass(510.0), grid=GRID)
    rel = A.relative_error_map(best, fid)
    from curling.critical import critical_curves
    cc = critical_curves(sis_mass(500.0), 10.0, grid=GRID)
    assert _is_png(F.plot_relative_error(rel, GRID, cc, tmp_path / "r.png"))
    area = A.area_vs_delta_mu(best, fid, GRID)
    assert _is_png(F.plot_area_vs_delta_mu({"point": area, "pixelated": area}, tmp_path / "a.png"))
    cm = A.conditional_median(best, fid)
    assert _is_png(F.plot_conditional_median(cm, tmp_path / "cm.png"))
    a, b = two_runs
    pa, pb = A.cosmology_pdf(a, smooth=0.02), A.cosmology_pdf(b, smooth=0.02)
    stacked = A.stack_pdfs([pa, pb])
    assert _is_png(F.plot_cosmology({"A": pa, "B": pb}, stacked, tmp_path / "cos.png"))
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]
    with pytest.raises(ValueError, match="path"):
        F.plot_area_vs_delta_mu(area, "")
