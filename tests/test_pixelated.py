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
    lk = Pixelated(sub, src, subsample=2, core=None, truncation=0.0, method="full")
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
    exact = Pixelated(img, src, subsample=1, truncation=0.0, method="full")
    short = Pixelated(img, src, subsample=1, truncation=1e-4, method="full")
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


def _fast_vs_full(cluster, thetas, tau, **options):
    """Fast render (default) against the full s x s sampling: every pixel within its reported
    bound and within tau sigma_pix; returns (busy, needed) pixel counts per draw."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    full = Pixelated(img, src, subsample=3, method="full")
    one = Pixelated(img, src, subsample=1, method="full", core=full.pack.core)
    fast = Pixelated(img, src, subsample=3, tolerance=tau, **options)
    assert fast.method == "fast" and full.method == "full"
    pri = curling.paper_priors(cluster.truth)
    m1, m2, m3 = (Model(cluster.mass, [lk], pri) for lk in (full, fast, one))
    counts = []
    for th in thetas:
        a = full.model_image(_state(m1, full, th))
        b = fast.model_image(_state(m2, fast, th))
        c = one.model_image(_state(m3, one, th))
        d = np.abs(a - b)
        assert np.all(d <= fast.last_bound * (1 + 1e-9) + 1e-14)
        assert np.all(fast.last_bound <= tau * img.noise * (1 + 1e-9))
        assert float(np.max(d / img.noise)) <= tau
        # the fast render samples s x s at least where the centre sample is off by > tau sigma
        counts.append((fast.last_n_busy, int(np.sum(np.abs(a - c) > tau * img.noise))))
        assert fast.last_n_busy >= counts[-1][1]
    return counts


def test_fast_within_tau_sigma_of_full(cluster):
    """The default fast render is within tau = 1e-3 sigma of the full 3 x 3 sampling at every
    pixel, at the truth and at prior draws (the bound is a priori; the twin checks it)."""
    m = Model.paper_setting(cluster, likelihood="pixelated")
    assert m.likelihoods[0].method == "fast" and m.likelihoods[0].tolerance == 1e-3
    rng = np.random.default_rng(5)
    thetas = [m.theta_from(cluster.truth["params"])] + list(m.space.sample(rng, 2))
    _fast_vs_full(cluster, thetas, 1e-3)


@pytest.mark.parametrize("options", [{"interpolate": False}, {"interp_step": 2, "block": 8},
                                     {"interp_max_error": math.inf}, {"tile": 16},
                                     {"tile": 2, "block": 8}])
def test_fast_options_within_tau_sigma(cluster, options):
    m = Model.paper_setting(cluster, likelihood="pixelated")
    rng = np.random.default_rng(11)
    _fast_vs_full(cluster, list(m.space.sample(rng, 1)), 1e-3, **options)


def test_unlit_tiles_are_empty_and_cost_nothing(cluster):
    """A source whose light cannot reach the field: every tile is classified empty from one ray
    each, the image is exactly 0 and the full 3 x 3 render (an independent computation) is within
    the reported bound of it; a source at the field's centre lights some tiles, not all."""
    img = cluster.pixel_image
    pri = curling.paper_priors(cluster.truth)
    far = cluster.modelling_sources[0].sersic().replace(x=300.0, y=-250.0)
    fast = Pixelated(img, [far])
    full = Pixelated(img, [far], method="full", core=fast.pack.core)
    mf, mu = Model(cluster.mass, [fast], pri), Model(cluster.mass, [full], pri)
    th = mf.theta_from(cluster.truth["params"])
    b = fast.model_image(_state(mf, fast, th))
    a = full.model_image(_state(mu, full, th))
    r = fast._fast
    assert r.last_n_empty_tiles == r.ntiles and r.last_n_tiles == 0
    assert np.all(b == 0.0)
    assert np.all(a <= fast.last_bound * (1 + 1e-9) + 1e-300)
    assert np.all(fast.last_bound <= 1e-3 * img.noise * (1 + 1e-9))
    lit = Pixelated(img, [cluster.modelling_sources[0].sersic()])
    ml = Model(cluster.mass, [lit], pri)
    lit.model_image(_state(ml, lit, th))
    assert 0 < lit._fast.last_n_empty_tiles < lit._fast.ntiles
    assert lit._fast.last_n_const_tiles > 0  # the faint wings: constant tiles are exercised


@pytest.mark.slow
def test_fast_within_tau_sigma_of_full_many_draws(cluster):
    """Slow tier: 40 draws from the prior, tau = 1e-3 (and a looser tau)."""
    m = Model.paper_setting(cluster, likelihood="pixelated")
    rng = np.random.default_rng(2024)
    counts = _fast_vs_full(cluster, list(m.space.sample(rng, 40)), 1e-3)
    busy, need = np.array(counts).T
    print("busy / needed pixels: median", np.median(busy / np.maximum(need, 1)))
    _fast_vs_full(cluster, list(m.space.sample(rng, 5)), 1e-2)


def test_fast_with_psf_and_mask(cluster):
    """With a PSF and a mask: still within tau sigma of the full sampling after convolution."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    y, x = np.mgrid[-3:4, -3:4]
    psf = np.exp(-(x ** 2 + y ** 2) / 2.0)
    mask = np.zeros(img.shape, bool)
    mask[:40] = True
    im2 = img.replace(psf=psf / psf.sum(), mask=mask)
    full = Pixelated(im2, src, method="full")
    fast = Pixelated(im2, src)
    pri = curling.paper_priors(cluster.truth)
    m1, m2 = Model(cluster.mass, [full], pri), Model(cluster.mass, [fast], pri)
    th = m1.theta_from(cluster.truth["params"])
    a = full.model_image(_state(m1, full, th))
    b = fast.model_image(_state(m2, fast, th))
    assert float(np.max(np.abs(a - b) / img.noise)) <= 1e-3


def test_method_options(cluster):
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    assert Pixelated(img, src).method == "fast"
    assert Pixelated(img, src, exact=True).method == "full"
    assert Pixelated(img, src, adaptive=False).method == "full"
    assert Pixelated(img, src, adaptive=True).adaptive
    with pytest.raises(ValueError, match="method must be 'fast' or 'full'"):
        Pixelated(img, src, method="quick")
    with pytest.raises(ValueError, match="contradicts"):
        Pixelated(img, src, method="full", exact=False)
    with pytest.raises(ValueError, match="block must be an integer"):
        Pixelated(img, src, block=0)
    with pytest.raises(TypeError, match="exact must be"):
        Pixelated(img, src, exact="yes")


def test_curvature_table_bounds_the_profile_hessian(cluster):
    """hsup / q^2 bounds the spectral norm of the Hessian of the cored profile (in the source
    plane), checked by finite differences of the renderer's own profile at random points."""
    from curling.likelihoods._fast_render import curvature_table
    from curling.sources import SersicPack
    src = [s.sersic() for s in cluster.modelling_sources]
    rc = 0.12
    pack = SersicPack.from_sources(src, 28.0, 1e-8, rc)
    N = 512
    rmax, table, gsup, rt = pack.radial_tables(N)
    hs = curvature_table(pack, rmax, N)
    rng = np.random.default_rng(3)
    d = 1e-4
    for k, s in enumerate(src):
        one = SersicPack.from_sources([s], 28.0, 1e-8, rc)
        R = np.exp(rng.uniform(np.log(0.005), np.log(5.0), 400))
        R = R[np.abs(R - rc) > 0.01]
        t = rng.uniform(0, 2 * np.pi, R.size)
        phi = math.radians(s.phi)
        xp, yp = R * np.cos(t), s.q * R * np.sin(t)  # elliptical radius R
        bx = s.x + xp * math.cos(phi) - yp * math.sin(phi)
        by = s.y + xp * math.sin(phi) + yp * math.cos(phi)
        f = one.intensity
        hxx = (f(bx + d, by) - 2 * f(bx, by) + f(bx - d, by)) / d ** 2
        hyy = (f(bx, by + d) - 2 * f(bx, by) + f(bx, by - d)) / d ** 2
        hxy = (f(bx + d, by + d) - f(bx + d, by - d) - f(bx - d, by + d) + f(bx - d, by - d)) \
            / (4 * d * d)
        norm = np.abs(0.5 * (hxx + hyy)) + np.sqrt(0.25 * (hxx - hyy) ** 2 + hxy ** 2)
        idx = np.floor(N * np.sqrt(R / rmax[k])).astype(int)
        assert np.all(hs[k, idx] / s.q ** 2 >= norm * (1 - 1e-3))
        assert np.all(hs[k] >= 0)


def test_full_chi2_per_pixel_at_truth_is_one(cluster):
    model = Model.paper_setting(cluster, likelihood="pixelated", options={"method": "full"})
    th = model.theta_from(cluster.truth["params"])
    n = model.likelihoods[0].n_pixels
    chi2 = _chi2(model, th)
    assert abs(chi2 - n) < 4 * math.sqrt(2 * n), (chi2 / n)


def test_source_images_add_up_and_are_bounded(cluster):
    """Per-source renders at unit I_e: times I_e they sum to the model image (full path), each
    within its bound of the full sampling (fast path)."""
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    full = Pixelated(img, src, method="full")
    fast = Pixelated(img, src)
    pri = curling.paper_priors(cluster.truth)
    m1, m2 = Model(cluster.mass, [full], pri), Model(cluster.mass, [fast], pri)
    th = m1.theta_from(cluster.truth["params"])
    st1 = _state(m1, full, th)
    a, _ = full.source_images(st1)
    ie = full.pack.i_e
    assert np.allclose(np.tensordot(ie, a, 1), full.model_image(st1), rtol=1e-12, atol=1e-15)
    b, bound = fast.source_images(_state(m2, fast, th))
    for k in range(len(src)):
        assert np.all(np.abs(a[k] - b[k]) * ie[k] <= bound[k] * ie[k] * (1 + 1e-9) + 1e-14)
        assert np.all(bound[k] * ie[k] <= 1e-3 * img.noise * (1 + 1e-9))


def test_fast_chi2_over_the_lit_tiles(cluster):
    """The fast chi2 (computed over the non-empty tiles only, the zero model's chi2 cached per
    tile) equals the chi2 of the fast image, its bound per pixel is the image's, it is within the
    bound's reach of the full 3 x 3 chi2, and it does not depend on the number of threads."""
    import numba

    from curling.kernels.pixels import pixel_chi2
    src = [s.sersic() for s in cluster.modelling_sources]
    img = cluster.pixel_image
    fast = Pixelated(img, src)
    full = Pixelated(img, src, method="full")
    pri = curling.paper_priors(cluster.truth)
    mf, mu = Model(cluster.mass, [fast], pri), Model(cluster.mass, [full], pri)
    rng = np.random.default_rng(8)
    thetas = [mf.theta_from(cluster.truth["params"])] + list(mf.space.sample(rng, 1))
    d, iv = fast._data, fast._inv_var
    for th in thetas:
        st = _state(mf, fast, th)
        c = fast.chi2(st)
        assert fast._fast.last_n_empty_supers > 0
        b = fast.last_bound.ravel().copy()
        m = fast.model_image(st).ravel()
        assert np.array_equal(b, fast.last_bound.ravel())
        dense = pixel_chi2(np.ascontiguousarray(m), d, iv, fast._used)
        assert abs(c - dense) <= 1e-12 * dense
        mfull = full.model_image(_state(mu, full, th)).ravel()
        reach = np.sum(((2.0 * np.abs(d - mfull) + b) * b * iv)[fast._used])
        assert abs(c - full.chi2(_state(mu, full, th))) <= reach * (1 + 1e-9) + 1e-9
        if numba.config.NUMBA_NUM_THREADS > 1:
            n0 = numba.get_num_threads()
            try:
                numba.set_num_threads(1)
                c1 = fast.chi2(_state(mf, fast, th + 1e-9))
                numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
                c2 = fast.chi2(_state(mf, fast, th + 1e-9))
            finally:
                numba.set_num_threads(n0)
            assert c1 == c2
