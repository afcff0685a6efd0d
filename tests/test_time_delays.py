"""Potentials, Fermat potentials, time delays and the time-delay likelihood.

Truths: finite differences of the potential against the analytic deflection, the SIS closed form
of the delay, a brute-force line-of-sight integral of the dPIE density, astropy's distances and
the exact 1/H0 scaling of delays.
"""
import math

import numpy as np
import pytest
from astropy import constants as const
from astropy import units as u
from scipy import integrate

from curling.cosmology import Cosmology
from curling.data.images import Family, Images
from curling.data.time_delays import TimeDelays
from curling.likelihoods.image_plane import ImagePlane
from curling.likelihoods.time_delay import TimeDelay
from curling.mass.components import DPIE, NFW, Members, Shear, b0_arcsec
from curling.mass.model import MassModel
from curling.model import Model
from curling.parameters import Uniform

Z_L, Z_S = 0.336, 1.95
RAD = math.pi / 648000.0

PROFILES = {
    "dpie_elliptical": DPIE("h", 1.0, 2.0, 0.4, 30.0, 5.0, 200.0, 800.0),
    "dpie_circular": DPIE("h", 1.0, 2.0, 0.0, 30.0, 5.0, 200.0, 800.0),
    "piemd_no_cut": DPIE("h", 1.0, 2.0, 0.3, 30.0, 5.0, math.inf, 800.0),
    "sie": DPIE("h", 1.0, 2.0, 0.3, -20.0, 0.0, math.inf, 800.0),
    "nfw": NFW("n", 1.0, 2.0, 0.1, 30.0, 20.0, 0.3),
    "shear": Shear("s", 0.1, 30.0),
    "members": Members("m", np.array([3.0, -5.0]), np.array([1.0, 7.0]), np.array([18.0, 19.0]),
                       18.0, 150.0, 0.1 * u.kpc, 40.0 * u.kpc,
                       e=np.array([0.2, 0.0]), theta=np.array([10.0, 0.0])),
}


def _points(n=60, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(-30.0, 30.0, n), rng.uniform(-30.0, 30.0, n)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_gradient_of_potential_is_deflection(name):
    m = MassModel([PROFILES[name]], Z_L)
    x, y = _points()
    h = 1e-3  # 4th-order central differences: truncation ~h^4, round-off ~1e-16 psi / h

    def d(dx, dy):
        p = [m.potential(x + k * dx, y + k * dy, Z_S) for k in (-2, -1, 1, 2)]
        return (p[0] - 8.0 * p[1] + 8.0 * p[2] - p[3]) / (12.0 * h)

    gx, gy = d(h, 0.0), d(0.0, h)
    ax, ay = m.deflection(x, y, Z_S)
    err = np.hypot(gx - ax, gy - ay) / np.hypot(ax, ay)
    assert np.max(err) < 1e-7


@pytest.mark.parametrize("rc, rt", [(5.0, 200.0), (5.0, math.inf), (0.0, math.inf)])
def test_potential_continuous_at_zero_ellipticity(rc, rt):
    x, y = _points()
    p0 = MassModel([DPIE("h", 1.0, 2.0, 0.0, 30.0, rc, rt, 800.0)], Z_L).potential(x, y, Z_S)
    for e in (1e-6, 1e-9, 1e-12):
        pe = MassModel([DPIE("h", 1.0, 2.0, e, 30.0, rc, rt, 800.0)], Z_L).potential(x, y, Z_S)
        # the potential changes linearly with e: |dpsi| <~ e psi
        assert np.max(np.abs(pe - p0)) <= 10.0 * e * np.max(np.abs(p0)) + 1e-9


def test_time_delay_distance_against_astropy():
    for cos in (Cosmology(), Cosmology(omega_m=0.25, w=-0.8, h=0.6739),
                Cosmology(omega_m=0.3, omega_de=0.6, h=0.72)):
        a = cos.to_astropy()
        want = ((1 + Z_L) * a.angular_diameter_distance(Z_L) * a.angular_diameter_distance(Z_S)
                / a.angular_diameter_distance(Z_L, Z_S)).to_value(u.Mpc)
        assert cos.time_delay_distance(Z_L, Z_S) == pytest.approx(want, rel=1e-10)
    # distance ratios do not depend on h; D_dt goes as 1/h
    c1, c2 = Cosmology(h=0.7), Cosmology(h=0.35)
    assert c1.dls_ds(Z_L, Z_S) == c2.dls_ds(Z_L, Z_S)
    assert c2.time_delay_distance(Z_L, Z_S) == pytest.approx(2 * c1.time_delay_distance(Z_L, Z_S),
                                                             rel=1e-13)
    with pytest.raises(ValueError, match="z_s"):
        c1.time_delay_distance(Z_L, 0.2)


def _d_dt_seconds(cos):
    """D_dt / c in seconds (astropy)."""
    a = cos.to_astropy()
    d = ((1 + Z_L) * a.angular_diameter_distance(Z_L) * a.angular_diameter_distance(Z_S)
         / a.angular_diameter_distance(Z_L, Z_S))
    return (d / const.c).to_value(u.s)


def test_sis_closed_form():
    cos = Cosmology(h=0.7039)
    m = MassModel([DPIE("sis", 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, 900.0)], Z_L, cos)
    # an SIS deflects by theta_E everywhere
    ax, _ = m.deflection(np.array([3.0, 40.0]), np.array([0.0, 0.0]), Z_S)
    assert ax[0] == pytest.approx(ax[1], rel=1e-12)
    t_e = ax[0]
    beta = 0.3 * t_e
    th_a, th_b = beta + t_e, t_e - beta  # images at +th_a and -th_b on the x axis
    dt = m.time_delays((np.array([th_a, -th_b]), np.zeros(2)), Z_S, beta=(beta, 0.0))
    want = _d_dt_seconds(cos) / 2.0 * ((th_a * RAD) ** 2 - (th_b * RAD) ** 2) / 86400.0
    assert dt[0] == 0.0
    assert dt[1] == pytest.approx(want, rel=1e-8)
    # the default source (barycentre of the mapped images) is the same point for exact images
    dt2 = m.time_delays((np.array([th_a, -th_b]), np.zeros(2)), Z_S)
    assert dt2[1] == pytest.approx(want, rel=1e-8)


def test_dpie_delay_against_line_of_sight_integral():
    """A circular dPIE: density rho ~ 1/((r^2 + a^2)(r^2 + s^2)) integrated along the line of
    sight and then over the enclosed area gives the deflection, whose integral is the potential."""
    a_c, s_c, sig = 3.0, 60.0, 1000.0
    cos = Cosmology()
    m = MassModel([DPIE("h", 0.0, 0.0, 0.0, 0.0, a_c, s_c, sig)], Z_L, cos)
    f = m.dls_ds(Z_S)
    b0 = float(b0_arcsec(sig)) * f

    def sigma_los(r):  # line-of-sight integral of the density (brute force, arbitrary units)
        return 2.0 * integrate.quad(lambda z: 1.0 / ((r * r + z * z + a_c ** 2)
                                                     * (r * r + z * z + s_c ** 2)),
                                    0.0, np.inf, epsabs=0, epsrel=1e-13, limit=200)[0]

    # the dPIE normalisation (Eliasdottir et al. 2007): kappa = b0/2 s/(s-a) (1/sqrt(a^2+R^2) -
    # 1/sqrt(s^2+R^2)) and the line-of-sight integral equals pi/(s^2-a^2) times the bracket
    norm = 0.5 * b0 * s_c / (s_c - a_c) * (s_c ** 2 - a_c ** 2) / math.pi

    def alpha(r):
        return 2.0 / r * norm * integrate.quad(lambda q: sigma_los(q) * q, 0.0, r,
                                               epsabs=0, epsrel=1e-12, limit=200)[0]

    r1, r2 = 4.0, 25.0
    dpsi = integrate.quad(alpha, r1, r2, epsabs=0, epsrel=1e-11, limit=200)[0]
    beta = (1.5, 0.0)
    th = np.array([r1, -r2])
    fermat = 0.5 * (th - beta[0]) ** 2 - np.array([0.0, dpsi])
    want = _d_dt_seconds(cos) * (fermat[1] - fermat[0]) * RAD ** 2 / 86400.0
    got = m.time_delays((th, np.zeros(2)), Z_S, beta=beta)[1]
    assert got == pytest.approx(want, rel=1e-8)


def test_time_delays_errors():
    m = MassModel([PROFILES["sie"]], Z_L)
    with pytest.raises(TypeError, match="images"):
        m.time_delays(3.0, Z_S)
    with pytest.raises(ValueError, match="reference"):
        m.time_delays((np.zeros(2), np.ones(2)), Z_S, reference=5)
    with pytest.raises(ValueError, match="z_s"):
        m.time_delays((np.zeros(2), np.ones(2)), 0.1)


# ------------------------------------------------------------------------------------------
# the likelihood
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lens():
    """An elliptical dPIE and a member, and the exact images of a point source at z = 1.95."""
    mass = MassModel([DPIE("halo", 0.0, 0.0, 0.3, 20.0, 3.0, 800.0, 1000.0),
                      DPIE("gal", 12.0, -4.0, 0.0, 0.0, 0.1, 20.0, 150.0)], Z_L,
                     Cosmology(h=0.7039))
    found = mass.images(1.2, -0.8, Z_S, domain=(-60.0, 60.0, -60.0, 60.0))
    keep = np.abs(found.mu) > 0.2
    x, y = found.x[keep], found.y[keep]
    assert x.size >= 3
    true = mass.time_delays((x, y), Z_S, beta=(1.2, -0.8))
    fam = Family("SN", Z_S, x, y, 0.01)
    delays = TimeDelays(fam.ids[1:], true[1:], 2.0, reference=fam.ids[0])
    return mass, Images([fam]), delays


@pytest.mark.parametrize("positions", ["predicted", "observed"])
def test_likelihood_at_truth_and_h0_scaling(lens, positions):
    mass, images, delays = lens
    free = {"cosmology.h0": Uniform(40.0, 100.0)}
    model = Model(mass, [TimeDelay(images, delays, positions=positions)], free)
    norm = delays.log_norm
    assert model.log_likelihood([70.39]) == pytest.approx(-norm, abs=1e-6)
    # delays scale as 1/H0: chi2(h0) = sum (dt (70.39/h0 - 1) / sigma)^2
    for h0 in (60.0, 75.0):
        chi2 = float(np.sum((delays.delays * (70.39 / h0 - 1.0) / delays.sigma) ** 2))
        assert model.log_likelihood([h0]) == pytest.approx(-0.5 * chi2 - norm, rel=1e-8)


def test_likelihood_combines_with_image_plane(lens):
    mass, images, delays = lens
    free = {"cosmology.h0": Uniform(40.0, 100.0), "halo.sigma": Uniform(900.0, 1100.0)}
    td = Model(mass, [TimeDelay(images, delays)], free)
    ip = Model(mass, [ImagePlane(images)], free)
    both = Model(mass, [ImagePlane(images), TimeDelay(images, delays)], free)
    theta = [68.0, 990.0]
    assert both.log_likelihood(theta) == pytest.approx(td.log_likelihood(theta)
                                                       + ip.log_likelihood(theta), rel=1e-12)
    # with omega_m free too, D_l follows the sampled cosmology
    free2 = dict(free, **{"cosmology.omega_m": Uniform(0.1, 0.9)})
    m2 = Model(mass, [TimeDelay(images, delays)], free2)
    assert m2.log_likelihood([70.39, 1000.0, 0.3]) == pytest.approx(-delays.log_norm, abs=1e-6)
    mm, cosmo = m2.mass_at([65.0, 1000.0, 0.3])
    assert cosmo.h == pytest.approx(0.65)


def test_likelihood_by_name_and_errors(lens):
    mass, images, delays = lens
    model = Model(mass, [("time_delay", {"images": images, "delays": delays})],
                  {"cosmology.h0": Uniform(40.0, 100.0)})
    assert model.likelihoods[0].name == "time_delay"
    with pytest.raises(TypeError, match="delays"):
        TimeDelay(images, [1.0, 2.0])
    with pytest.raises(ValueError, match="positions"):
        TimeDelay(images, delays, positions="lens")
    with pytest.raises(ValueError, match="taylor_radius"):
        TimeDelay(images, delays, taylor_radius=-1.0)
    with pytest.raises(ValueError, match="taylor_step"):
        TimeDelay(images, delays, taylor_step=0.0)
    with pytest.raises(ValueError, match="not in the images"):
        TimeDelay(images, TimeDelays(["Xb"], [3.0], 1.0, reference="SNa"))
    with pytest.raises(ValueError, match="reference"):
        TimeDelays(["a", "b"], [1.0, 2.0], 1.0, reference="a")
    with pytest.raises(ValueError, match="sigma"):
        TimeDelays(["b"], [1.0], -1.0, reference="a")
    with pytest.raises(ValueError, match="delays"):
        TimeDelays(["b", "c"], [1.0], 1.0, reference="a")


# ------------------------------------------------------------------------------------------
# the lensed-supernova mock
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def macs0138():
    from curling import clusters
    return clusters.load("macs0138", 0)


def test_macs0138_mock(macs0138):
    c = macs0138
    assert c.spec.z_lens == 0.336 and c.images.families[0].z == 1.95
    assert c.has_supernova and "macs0138" not in __import__("curling").clusters.available()
    sn = c.modelling_sources[0]
    # the supernova sits at the host's centre: its images are the host-centre images of family 1
    true = c.true_time_delays
    assert len(true) + 1 == len(c.images.families[0]) >= 3
    assert np.all(true.delays > 0)  # relative to the first-arriving image
    # delays re-derived from the Fermat potential of the true model at the true images
    fam = c.true_images.families[0]
    k = {i: j for j, i in enumerate(fam.ids)}
    t = c.mass.time_delays((fam.x, fam.y), sn.z, beta=(sn.x, sn.y), reference=k[true.reference])
    np.testing.assert_allclose(true.delays, t[[k[i] for i in true.ids]], rtol=1e-12)
    noise = (c.time_delays.delays - true.delays) / true.sigma
    assert np.all(np.abs(noise) < 5) and np.any(noise != 0)
    assert c.truth["params"]["cosmology.h0"] == pytest.approx(70.0)
    with pytest.raises(ValueError, match="no lensed supernova"):
        __import__("curling").clusters.load("a2744", 0).true_time_delays


def test_macs0138_h0_likelihood_peaks_at_truth(macs0138):
    c = macs0138
    obs = {"images": c.true_images, "time_delays": c.true_time_delays}
    lk = [ImagePlane.for_cluster(c, obs), TimeDelay.for_cluster(c, obs)]
    model = Model(c.mass, lk, {"cosmology.h0": Uniform(50.0, 90.0)})
    norm = c.true_time_delays.log_norm
    alone = Model(c.mass, [TimeDelay.for_cluster(c, obs)], {"cosmology.h0": Uniform(50.0, 90.0)})
    assert alone.log_likelihood([70.0]) == pytest.approx(-norm, abs=1e-4)
    grid = np.linspace(60.0, 80.0, 41)
    lp = [model.log_prob([h]) for h in grid]
    assert grid[int(np.argmax(lp))] == pytest.approx(70.0, abs=0.5)


# ------------------------------------------------------------------------------------------
# the fast path: shared image-plane predictions, the compiled Fermat potentials
# ------------------------------------------------------------------------------------------
def _near_truth(model, cluster, n=6, seed=0):
    rng = np.random.default_rng(seed)
    t0 = model.theta_from(dict(cluster.truth["params"], **{"cosmology.h0": 70.0}))
    lo = np.array([model.priors[k].low for k in model.param_names])
    hi = np.array([model.priors[k].high for k in model.param_names])
    return t0 + 0.01 * (hi - lo) * rng.uniform(-1, 1, (n, t0.size))


@pytest.mark.parametrize("name", ["a2744", "macs0138"])
def test_taylor_of_far_lenses_against_exact_potential(name):
    """The expansions of the lenses farther than 5" from family 1 (the cluster halo included)
    about the grid of centres, against their exact potential at displaced images (the kernel
    with step 0): the error in days of delay (the docstring's bound), at displacements on and
    off the grid."""
    from curling import clusters
    from curling.kernels.time_delay import NTAYLOR, fermat_dpie, taylor_grid_dpie
    from curling.mass.model import DAYS_PER_MPC_ARCSEC2
    from curling.mass.profiles import empty_block
    c = clusters.load(name, 0)
    rows = c.mass.packs["dpie"].block
    f = c.images.families[0]
    far = np.ascontiguousarray(rows[:, np.hypot(rows[0][:, None] - f.x,
                                                rows[1][:, None] - f.y).min(1) > 5.0])
    dls = np.array([c.mass.dls_ds(f.z)])
    days = c.mass.cosmology.time_delay_distance(c.mass.z_lens, f.z) * DAYS_PER_MPC_ARCSEC2
    half, step = 4, 0.5
    co = np.zeros((f.x.size, 2 * half + 1, 2 * half + 1, NTAYLOR))
    taylor_grid_dpie(f.x, f.y, far, step, half, 1e-3, co)
    zero = np.zeros(f.x.size)
    fam = np.zeros(f.x.size, dtype=np.int64)
    none = empty_block("dpie")
    rng = np.random.default_rng(3)
    for d in (0.05, 0.3, 1.0, 2.0, 3.0):
        for ang in rng.uniform(0.0, 2 * np.pi, 12):
            xp, yp = f.x + d * np.cos(ang), f.y + d * np.sin(ang)
            t_grid, t_exact = np.empty(f.x.size), np.empty(f.x.size)
            n_exact = fermat_dpie(f.x, f.y, zero, zero, xp, yp, fam, 1, dls, co, step, far,
                                  none, none, t_grid)
            assert fermat_dpie(f.x, f.y, zero, zero, xp, yp, fam, 1, dls, co, 0.0, far, none,
                               none, t_exact) == f.x.size
            # 3": off the grid for some images (|dx| or |dy| > 2.25"), exact there
            assert (n_exact == 0) == (d * max(abs(np.cos(ang)), abs(np.sin(ang))) < 2.25)
            assert np.max(np.abs(t_grid - t_exact)) * days < 1e-3


def test_shared_predictions_and_compiled_fermat_match_the_plain_path():
    """On the A2744-like mock (223 members, family 1 as the point source): the term with the
    image-plane predictions shared equals the one solving by itself, the compiled Fermat
    potentials with the expansion equal the exact ones (within the expansion's error) and the
    NumPy path of any profile."""
    from curling import clusters
    from curling.likelihoods.base import State
    from curling.parameters import paper_priors
    c = clusters.load("a2744", 0)
    fam = c.true_images.families[0]
    t = c.mass.time_delays((fam.x, fam.y), fam.z)
    delays = TimeDelays(fam.ids[1:], t[1:], 2.0, reference=fam.ids[0])
    free = dict(paper_priors(c.truth), **{"cosmology.h0": Uniform(40.0, 100.0)})
    ip = Model(c.mass, [ImagePlane.for_cluster(c)], free)
    both = Model(c.mass, [ImagePlane.for_cluster(c), TimeDelay(c.images, delays)], free)
    first = Model(c.mass, [TimeDelay(c.images, delays), ImagePlane.for_cluster(c)], free)
    exact = Model(c.mass, [TimeDelay(c.images, delays, taylor_radius=0.0)], free)
    plain = Model(c.mass, [TimeDelay(c.images, delays, taylor_radius=0.0)], free)
    plain.likelihoods[0]._compiled = False  # the NumPy path (the one of non-dPIE profiles)
    td = both.likelihoods[1]
    assert td._near_rows.shape[1] >= 1 and td._far_rows.shape[1] > 200
    nfinite = 0
    for theta in _near_truth(both, c, n=8):
        a, b = both.log_prob(theta), first.log_prob(theta)
        if not np.isfinite(a):
            assert not np.isfinite(b) and not np.isfinite(ip.log_prob(theta))
            continue
        nfinite += 1
        # shared (image plane first) and own solves (time delay first) give the same value
        assert a == pytest.approx(b, abs=1e-9)
        params = dict(zip(both.param_names, theta.tolist()))
        sl = both._slices[1]
        shared = {}
        ip_lk = both.likelihoods[0]
        ip_lk.log_likelihood(State(params, both._dls_fixed[both._slices[0]],
                                   both.fast.packs(params), both.fast, shared))
        st = State(params, both._dls_fixed[sl], both.fast.packs(params), both.fast, shared)
        assert td._shared(st) is not None
        d_fast = td.predict(st)[0]
        ex = exact.likelihoods[0]
        st2 = State(params, exact._dls_fixed, exact.fast.packs(params), exact.fast)
        d_exact = ex.predict(st2)[0]
        d_plain = plain.likelihoods[0].predict(State(params, plain._dls_fixed,
                                                     plain.fast.packs(params), plain.fast))[0]
        np.testing.assert_allclose(d_exact, d_plain, rtol=0, atol=1e-6)
        np.testing.assert_allclose(d_fast, d_exact, rtol=0, atol=0.01)
    assert nfinite >= 4


def test_fit_priors_free_h0_fixed_omega_m():
    """The free parameters of ``curling fit`` with time_delay: the default ones with H0 free and
    Omega_m, w fixed (the main case of CURLING II)."""
    from curling.parameters import paper_priors
    from curling.runs import build_model
    base = paper_priors({"params": {"halo1.x": 0.0, "halo1.y": 0.0, "halo1.theta": 10.0}})
    p = TimeDelay.fit_priors(base)
    assert "cosmology.omega_m" not in p and "cosmology.w" not in p
    h0 = p["cosmology.h0"]
    assert isinstance(h0, Uniform) and (h0.low, h0.high) == TimeDelay.H0_PRIOR
    assert [k for k in p if k.startswith("halo1.")] == [k for k in base if k.startswith("halo1.")]
    assert "free" in __import__("inspect").signature(build_model).parameters


@pytest.mark.slow
def test_macs0138_h0_recovered_blind_start(macs0138):
    """time_delay + image_plane on the noisy mock (0.1" positions, 2-day delays), halo1's 7
    parameters and H0 free (the priors of ``curling fit``), a blind start (as ``curling fit
    --start map``: a source-plane MAP from 8 prior draws, refined on the joint likelihood), then
    emcee: the input H0 = 70 lies within the posterior (3 half-widths of the 16-84 % interval of
    the median), which is much narrower than the prior."""
    from curling.likelihoods.source_plane import SourcePlane
    from curling.optimize import find_map
    from curling.parameters import paper_priors
    from curling.samplers.emcee import EmceeSampler
    c = macs0138
    free = TimeDelay.fit_priors(paper_priors(c.truth))
    model = Model(c.mass, [ImagePlane.for_cluster(c), TimeDelay.for_cluster(c)], free)
    pre = find_map(Model(c.mass, [SourcePlane.for_cluster(c)], free), nstart=8, seed=0)
    assert model.log_prob(pre.theta) > -math.inf
    start = find_map(model, nstart=0, x0=pre.theta, seed=0)
    res = EmceeSampler(nwalkers=32, nsteps=2500, burn=1000, seed=3, start=start,
                       init_scale=1e-3, progress=False).run(model)
    lo, med, hi = res.quantiles([0.16, 0.5, 0.84])[:, model.param_names.index("cosmology.h0")]
    print(f"H0 = {med:.2f} +{hi - med:.2f} -{med - lo:.2f}")
    assert abs(med - 70.0) < 3.0 * 0.5 * (hi - lo)
    assert hi - lo < 10.0  # the delays constrain H0 far better than the prior (60 wide)


@pytest.mark.slow
def test_macs0138_h0_recovered_from_the_staged_search(macs0138):
    """time_delay + image_plane on the noisy mock, halo1's 7 parameters and H0 free (the priors
    of ``curling fit``), started blind as ``curling fit --start search``: the staged search from
    the priors (presearch: the source plane with the fit's free parameters less H0, Omega_m and
    w fixed as in the fit), walkers from its curvature, then emcee: the input H0 = 70 lies
    within the posterior (3 half-widths of the 16-84 % interval of the median), which is much
    narrower than the prior; the search itself never sees the input values. H0's prior is
    50-110 km/s/Mpc here: the search starts H0 at its prior's midpoint, which for ``curling
    fit``'s 40-100 is the input value itself."""
    from curling.likelihoods.source_plane import SourcePlane
    from curling.parameters import paper_priors
    from curling.samplers.emcee import EmceeSampler
    from curling.search import search
    c = macs0138
    free = {**TimeDelay.fit_priors(paper_priors(c.truth)), "cosmology.h0": Uniform(50.0, 110.0)}
    model = Model(c.mass, [ImagePlane.for_cluster(c), TimeDelay.for_cluster(c)], free)
    pre = Model(c.mass, [SourcePlane.for_cluster(c)],
                {k: v for k, v in free.items() if k != "cosmology.h0"})
    found = search(model, presearch=pre, seed=0, out=None)
    assert found.log_prob > -math.inf
    res = EmceeSampler(nwalkers=32, nsteps=2500, burn=1000, seed=3,
                       start=found.walkers(32, model, seed=3), progress=False).run(model)
    lo, med, hi = res.quantiles([0.16, 0.5, 0.84])[:, model.param_names.index("cosmology.h0")]
    print(f"H0 = {med:.2f} +{hi - med:.2f} -{med - lo:.2f}; search at H0 = "
          f"{found.best_fit['cosmology.h0']:.2f} ({found.ncall} calls)")
    assert abs(med - 70.0) < 3.0 * 0.5 * (hi - lo)
    assert hi - lo < 10.0


@pytest.mark.slow
def test_time_delay_experiment_example_quick(tmp_path):
    """examples/time_delay_experiment.py --quick --free-omega-m runs as written (simulate,
    curling fit, the pixelated fit, the fit with Omega_m free, the table and the figure) and
    reports its short chains unconverged."""
    import importlib.util
    import json
    from pathlib import Path

    from curling.results import Results
    path = Path(__file__).resolve().parents[1] / "examples" / "time_delay_experiment.py"
    spec = importlib.util.spec_from_file_location("time_delay_experiment", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    table = mod.main(["--quick", "--free-omega-m", "--quiet", "--out", str(tmp_path)])
    assert set(table["fits"]) == {"time_delay + image_plane", "time_delay + pixelated",
                                  "time_delay + image_plane, Omega_m free"}
    assert json.loads((tmp_path / "h0.json").read_text())["input_h0"] == pytest.approx(70.0)
    assert (tmp_path / "h0.png").stat().st_size > 0
    for v in table["fits"].values():
        assert 40.0 <= v["h0"][0] <= 100.0
        # a 60-step (or 4-step) chain is reported unconverged, with its length in tau
        assert v["converged"] is False and v["verdict"].startswith("unconverged")
        assert v["nsteps"] == v["step_limit"] and v["ncall"] >= v["nwalkers"] * v["nsteps"]
    om = Results.load(tmp_path / "macs0138" / "fits" / "image_plane+time_delay_omega_m-emcee"
                      / "results.h5")
    assert "cosmology.omega_m" in om.param_names and "cosmology.w" not in om.param_names


def test_write_par_refuses_a_free_h0(lens, tmp_path):
    """Lenstool's cosmolimit block has no H0 limit: a free H0 is refused naming the keywords it
    has; the same model with H0 fixed is written."""
    from curling.io.par_writer import write_par
    mass, images, delays = lens
    model = Model(mass, [TimeDelay(images, delays)], {"cosmology.h0": Uniform(40.0, 100.0),
                                                      "halo.sigma": Uniform(900.0, 1100.0)})
    with pytest.raises(ValueError, match=r"cosmology\.h0.*cosmolimit.*omega.*wX"):
        write_par(tmp_path / "m.par", model)
    fixed = Model(mass, [TimeDelay(images, delays)], {"halo.sigma": Uniform(900.0, 1100.0)})
    write_par(tmp_path / "m.par", fixed)
    assert "H0 70.39" in (tmp_path / "m.par").read_text()
