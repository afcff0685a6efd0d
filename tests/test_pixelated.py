"""The pixelated likelihood (paper Eq. 13) against its brute-force twin and the truth."""
import math

import numpy as np
import pytest
from scipy import special

import curling
from curling import Model, PixelImage
from curling.likelihoods.pixelated import Pixelated


@pytest.fixture(scope="module")
def cluster():
    return curling.clusters.load("a2744", seed=0)


@pytest.fixture(scope="module")
def model(cluster):
    return Model.paper_setting(cluster, likelihood="pixelated")


def _chi2(m, theta):
    lk = m.likelihoods[0]
    return -2.0 * m.log_likelihood(theta) - lk.lhood0


def test_chi2_per_pixel_at_truth_is_one(cluster, model):
    """At the true parameters the residuals are the noise: chi2 ~ N +- sqrt(2N)."""
    th = model.theta_from(cluster.truth["params"])
    n = model.likelihoods[0].n_pixels
    chi2 = _chi2(model, th)
    assert abs(chi2 - n) < 4 * math.sqrt(2 * n), (chi2 / n)


def _twin_image(mass, sources, image, s):
    """Brute force: MassModel deflection at every sub-pixel, the Sérsic formula of SPEC 5
    written out, the mean over sub-pixels times the pixel area."""
    ny, nx = image.shape
    ps = image.pixel_scale
    off = (np.arange(s) + 0.5) / s - 0.5
    xc = (np.arange(nx) - (nx - 1) / 2) * ps + image.center[0]
    yc = (np.arange(ny) - (ny - 1) / 2) * ps + image.center[1]
    X, Y = np.broadcast_arrays(xc[None, :, None, None] + off[None, None, None, :] * ps,
                               yc[:, None, None, None] + off[None, None, :, None] * ps)
    ax, ay = mass.deflection(X, Y, dls_ds=1.0)
    out = np.zeros((ny, nx))
    for src in sources:
        f = mass.dls_ds(src.z)
        bx = X - f * ax - src.x
        by = Y - f * ay - src.y
        phi = math.radians(src.phi)
        xp = math.cos(phi) * bx + math.sin(phi) * by
        yp = -math.sin(phi) * bx + math.cos(phi) * by
        R = np.sqrt(xp ** 2 + (yp / src.q) ** 2)
        bn = special.gammaincinv(2 * src.n, 0.5)
        flux = 10 ** (-0.4 * (src.mag - 28.0))
        ie = flux / (2 * math.pi * src.n * src.q * src.r_eff ** 2 * math.exp(bn)
                     * math.gamma(2 * src.n) / bn ** (2 * src.n))
        out += (ie * np.exp(-bn * ((R / src.r_eff) ** (1 / src.n) - 1))).mean(axis=(2, 3)) * ps * ps
    return out


def test_fast_equals_brute_force_twin(cluster):
    """Shortcuts off (truncation 0, no core): fast = twin to 1e-8 at random parameters."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    # a 60 x 60 cut-out holding arcs, to keep the twin cheap
    data = img.data[150:210, 100:160]
    sub = PixelImage(data, img.noise[150:210, 100:160], 0.18,
                     center=((130 - 199.5) * 0.18, (180 - 199.5) * 0.18))
    lk = Pixelated(sub, src, subsample=2, core=None, truncation=0.0)
    m = Model(cluster.mass, [lk], curling.paper_priors(cluster.truth))
    rng = np.random.default_rng(1)
    for _ in range(3):
        theta = m.space.sample(rng, 1)[0] if hasattr(m.space, "sample") else None
        params = dict(zip(m.param_names, theta))
        mass = cluster.mass.replace({k: v for k, v in params.items() if k.startswith("halo1.")})
        cosmo = cluster.mass.cosmology.clone(omega_m=params["cosmology.omega_m"],
                                             w=params["cosmology.w"])
        twin_mass = curling.MassModel(mass.components, mass.z_lens, mass.cosmology)

        class _M:  # the twin's model: the sampled cosmology changes only D_ls/D_s
            def deflection(self, X, Y, dls_ds):
                return twin_mass.deflection(X, Y, dls_ds=dls_ds)

            def dls_ds(self, z):
                return cosmo.dls_ds(mass.z_lens, z)

        twin = _twin_image(_M(), src, sub, 2)
        chi2_twin = np.sum(((data - twin) / sub.noise) ** 2)
        chi2_fast = -2 * m.log_likelihood(theta) - lk.lhood0
        assert chi2_fast == pytest.approx(chi2_twin, rel=1e-8)


def test_truncation_shortcut_is_within_its_bound(cluster):
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    exact = Pixelated(img, src, subsample=1, truncation=0.0)
    short = Pixelated(img, src, subsample=1, truncation=1e-4)
    m1 = Model(cluster.mass, [exact], curling.paper_priors(cluster.truth))
    m2 = Model(cluster.mass, [short], curling.paper_priors(cluster.truth))
    th = m1.theta_from(cluster.truth["params"])
    from curling.likelihoods.base import State
    st1 = State(dict(zip(m1.param_names, th)), m1._dls_fixed if not m1.cosmology_free else
                curling.cosmology.dls_ds_fast(0.4, exact.redshifts, 0.3, -1.0, np.empty(3)),
                m1.fast.packs(dict(zip(m1.param_names, th))), m1.fast)
    st2 = State(st1.params, st1.dls_ds, m2.fast.packs(st1.params), m2.fast)
    d = np.abs(exact.model_image(st1) - short.model_image(st2))
    bound = 1e-4 * sum(s.I_e() for s in src) * 0.18 ** 2
    assert d.max() <= bound


def test_scan_minimum_at_truth(cluster):
    """Noise-free data: the chi2 along each of a few parameters is smallest at the truth."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    clean = PixelImage(cluster.pixel_truth(), img.noise, 0.18)
    m = Model(cluster.mass, [Pixelated(clean, src)], curling.paper_priors(cluster.truth))
    th0 = m.theta_from(cluster.truth["params"])
    for name, step in (("halo1.sigma", 2.0), ("halo1.x", 0.05), ("cosmology.w", 0.05)):
        i = m.param_names.index(name)
        vals = th0[i] + step * np.arange(-2, 3)
        chi = []
        for v in vals:
            t = th0.copy()
            t[i] = v
            chi.append(_chi2(m, t))
        assert int(np.argmin(chi)) == 2, (name, chi)


def test_joint_likelihood_adds(cluster):
    joint = Model.paper_setting(cluster, likelihood=["source_plane", "pixelated"])
    a = Model.paper_setting(cluster, likelihood="source_plane")
    b = Model.paper_setting(cluster, likelihood="pixelated")
    th = joint.theta_from(cluster.truth["params"])
    th[6] += 3.0
    assert joint.log_likelihood(th) == pytest.approx(a.log_likelihood(th) + b.log_likelihood(th),
                                                     rel=1e-12)


def test_bad_input(cluster):
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    with pytest.raises(TypeError, match="PixelImage"):
        Pixelated(img.data, src)
    with pytest.raises(ValueError, match="subsample must be an integer >= 1"):
        Pixelated(img, src, subsample=0)
    with pytest.raises(ValueError, match="at least one Sersic"):
        Pixelated(img, [])
    near = curling.Sersic(0.0, 0.0, 25.0, 0.5, 1.0, 0.8, 0.0, 0.3)
    with pytest.raises(ValueError, match="not behind the lens"):
        Model(cluster.mass, [Pixelated(img, [near])], curling.paper_priors(cluster.truth))
    with pytest.raises(ValueError):
        PixelImage(img.data, img.noise[:-1], 0.18)
    noise = img.noise.copy()
    noise[3, 4] = 0.0
    with pytest.raises(ValueError):
        PixelImage(img.data, noise, 0.18)


def _state(m, lk, theta):
    from curling.likelihoods.base import State
    p = dict(zip(m.param_names, theta))
    dls = curling.cosmology.dls_ds_fast(m.fast.mass.z_lens, lk.redshifts, p["cosmology.omega_m"],
                                        p["cosmology.w"], np.empty(len(lk.redshifts)))
    return State(p, dls, m.fast.packs(p), m.fast)


@pytest.mark.parametrize("interpolate", [False, True])
def test_adaptive_within_its_bound(cluster, interpolate):
    """Adaptive sampling (and the interpolated free deflection) against full 3 x 3 sampling:
    every pixel within its reported bound, and the bound within tolerance * sigma."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    full = Pixelated(img, src, subsample=3)
    tau = 1e-2
    ad = Pixelated(img, src, subsample=3, adaptive=True, tolerance=tau, interpolate=interpolate)
    m1 = Model(cluster.mass, [full], curling.paper_priors(cluster.truth))
    m2 = Model(cluster.mass, [ad], curling.paper_priors(cluster.truth))
    rng = np.random.default_rng(5)
    thetas = [m1.theta_from(cluster.truth["params"])] + list(m1.space.sample(rng, 2))
    for th in thetas:
        a = full.model_image(_state(m1, full, th))
        b = ad.model_image(_state(m2, ad, th))
        assert ad.last_n_busy > 0
        assert np.all(np.abs(a - b) <= ad.last_bound * (1 + 1e-9) + 1e-14)
        assert np.all(ad.last_bound <= tau * img.noise * (1 + 1e-9))


def test_adaptive_chi2_per_pixel_at_truth_is_one(cluster):
    model = Model.paper_setting(cluster, likelihood="pixelated", options={"adaptive": True})
    th = model.theta_from(cluster.truth["params"])
    n = model.likelihoods[0].n_pixels
    chi2 = _chi2(model, th)
    assert abs(chi2 - n) < 4 * math.sqrt(2 * n), (chi2 / n)
