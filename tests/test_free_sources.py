"""Free Sérsic sources in the pixelated likelihood: shape parameters sampled, fluxes solved by
non-negative least squares (curling/likelihoods/_source_light.py, curling/kernels/nnls.py)."""
import math

import numpy as np
import pytest
from scipy import optimize

import curling
from curling import MassModel, Model, PixelImage, Sersic, Uniform
from curling.kernels import nnls as kn
from curling.likelihoods import _source_light as sl
from curling.likelihoods.base import State
from curling.likelihoods.pixelated import Pixelated
from curling.mass.components import DPIE

LENS = ("halo1.x", "halo1.y", "halo1.e", "halo1.theta", "halo1.sigma")
SHAPE = sl.SHAPE_PARAMS


# -- the non-negative least squares ----------------------------------------------------------
def test_nnls_matches_scipy():
    """Random problems (active constraints, rank-deficient columns, k = 1..7): the same chi2 as
    scipy.optimize.nnls and the same amplitudes where the solution is unique."""
    rng = np.random.default_rng(0)
    n_active = 0
    for trial in range(600):
        k = int(rng.integers(1, 8))
        n = int(rng.integers(k, 50))
        E = rng.normal(size=(n, k))
        f = rng.normal(size=n)
        degenerate = trial % 4 == 0 and k > 1
        if degenerate:
            E[:, 0] = E[:, -1]
        A, b = E.T @ E, E.T @ f
        x = np.empty(k)
        it = kn.nnls_gram(A, b, x)
        xs, _ = optimize.nnls(E, f)
        assert it > 0 and np.all(x >= 0)
        c1, c2 = np.sum((E @ x - f) ** 2), np.sum((E @ xs - f) ** 2)
        assert c1 <= c2 + 1e-10 * max(1.0, c2), (trial, x, xs)
        if not degenerate:
            np.testing.assert_allclose(x, xs, rtol=1e-8, atol=1e-10)
        n_active += int(np.any(xs == 0))
    assert n_active > 100  # the constraints were active in many problems


def test_nnls_positive_truth_and_zero_column():
    """A model with positive amplitudes is recovered exactly; a source with no light gets 0."""
    rng = np.random.default_rng(1)
    T = np.abs(rng.normal(size=(3, 500)))
    T[1] = 0.0
    a = np.array([2.0, 5.0, 0.5])
    d = a @ T
    w = np.full(500, 4.0)
    used = np.ones(500, bool)
    A, b, x = np.empty((3, 3)), np.empty(3), np.empty(3)
    kn.gram(T, d, w, used, A, b)
    np.testing.assert_allclose(A, (T * w) @ T.T, rtol=1e-13)
    np.testing.assert_allclose(b, (T * w) @ d, rtol=1e-13)
    kn.nnls_gram(A, b, x)
    np.testing.assert_allclose(x, [2.0, 0.0, 0.5], rtol=1e-12)
    model = np.empty(500)
    assert kn.amplitude_chi2(T, x, d, w, used, model) < 1e-20
    np.testing.assert_allclose(model, x @ T, rtol=1e-14)


# -- a small lens ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def toy():
    """A dPIE halo, two Sérsic sources at z = 2 and 3 and their noise-free 48 x 48 image."""
    return _toy(48, 0.375)


@pytest.fixture(scope="module")
def toy_fine():
    """The same lens on 96 x 96 pixels of 0.1": pixels small enough that the fast render
    centre-samples and interpolates most of them (at 0.375" every lit pixel is exact)."""
    return _toy(96, 0.1)


def _toy(n, ps):
    mass = MassModel([DPIE("halo1", 0.0, 0.0, 0.3, 20.0, 2.0, 300.0, 600.0)], 0.3)
    src = [Sersic(0.4, 0.3, 23.0, 0.5, 1.5, 0.7, 30.0, 2.0),
           Sersic(-0.8, 0.5, 23.5, 0.4, 1.0, 0.6, -40.0, 3.0)]
    noise = np.full((n, n), 0.02)
    lk0 = Pixelated(PixelImage(np.zeros((n, n)), noise, ps), src, subsample=2,
                    method="full")
    m0 = Model(mass, [lk0], {})
    data = lk0.model_image(State({}, m0._dls_fixed, m0.fast.packs({}), m0.fast))
    truth = dict(zip(("halo1.x", "halo1.y", "halo1.e", "halo1.theta", "halo1.sigma"),
                     (0.0, 0.0, 0.3, 20.0, 600.0)))
    for k, s in enumerate(src):
        truth.update({f"source{k + 1}.{p}": getattr(s, p) for p in SHAPE})
    priors = {"halo1.x": Uniform(-3, 3), "halo1.y": Uniform(-3, 3), "halo1.e": Uniform(0, 0.9),
              "halo1.theta": Uniform(-30, 70), "halo1.sigma": Uniform(300, 900)}
    return dict(mass=mass, src=src, image=PixelImage(data, noise, ps), truth=truth,
                priors=priors)


def _free_model(toy, free=True):
    lk = Pixelated(toy["image"], toy["src"], subsample=2, free_sources=free)
    return Model(toy["mass"], [lk], toy["priors"]), lk


def _residuals(model, lk, theta):
    model.log_likelihood(theta)
    m = lk._light.model if lk._light is not None else None
    if m is None:
        p = dict(zip(model.param_names, theta))
        m = lk.model_image(State(p, model._dls_fixed, model.fast.packs(p), model.fast)).ravel()
    return ((lk._data - m) / lk._noise)[lk._used]


def test_names_and_default_priors(toy):
    m, lk = _free_model(toy)
    assert m.param_names == LENS + tuple(sl.source_param_names(2))
    assert lk.free_sources == tuple(sl.source_param_names(2))
    s = toy["src"][0]
    p = m.priors
    assert p["source1.x"].bounds == (s.x - 1.0, s.x + 1.0)
    assert p["source1.r_eff"].bounds == (s.r_eff / 5.0, s.r_eff * 5.0)
    assert p["source1.q"].bounds == (0.05, 1.0)
    # a user prior replaces the default; Model priors take precedence over both
    lk2 = Pixelated(toy["image"], toy["src"], subsample=2, free_sources=["source2.x", "source1.n"],
                    source_priors={"source1.n": Uniform(1.0, 2.0)})
    m2 = Model(toy["mass"], [lk2], {**toy["priors"], "source2.x": Uniform(-1.0, 0.0)})
    assert m2.param_names[-2:] == ("source2.x", "source1.n")
    assert m2.priors["source1.n"].bounds == (1.0, 2.0)
    assert m2.priors["source2.x"].bounds == (-1.0, 0.0)
    assert lk2.free_sources == ("source1.n", "source2.x")


def test_fluxes_solved_at_the_input(toy):
    """At the input values on noise-free data: chi2 = 0 and the solved fluxes are the input
    ones (10^(-0.4 (mag - 28)) e-/s)."""
    m, lk = _free_model(toy)
    th = m.theta_from(toy["truth"])
    chi2 = -2.0 * m.log_likelihood(th) - lk.lhood0
    assert abs(chi2) < 1e-12
    np.testing.assert_allclose(lk.source_fluxes, [s.total_flux() for s in toy["src"]], rtol=1e-10)
    # amplitudes only (the shapes fixed): the same optimum
    m0, lk0 = _free_model(toy, free=[])
    assert m0.param_names == LENS
    assert abs(-2.0 * m0.log_likelihood(m0.theta_from(toy["truth"])) - lk0.lhood0) < 1e-12
    np.testing.assert_allclose(lk0.source_fluxes, lk.source_fluxes, rtol=1e-12)


def test_joint_optimum_is_the_input(toy):
    """Lens (5) and source shapes (2 x 6) from a perturbed start, fluxes solved: the optimiser
    returns the input values to 1e-6 (relative to the start's offsets) and the input fluxes."""
    m, lk = _free_model(toy)
    t0 = m.theta_from(toy["truth"])
    scale = np.array([0.05, 0.05, 0.01, 1.0, 5.0] + [0.02, 0.02, 0.02, 0.05, 0.02, 2.0] * 2)
    start = t0 + np.random.default_rng(3).normal(0.0, 1.0, t0.size) * scale
    assert -2.0 * m.log_likelihood(start) - lk.lhood0 > 1e4
    fit = optimize.least_squares(lambda u: _residuals(m, lk, start + u * scale),
                                 np.zeros(t0.size), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    th = start + fit.x * scale
    np.testing.assert_allclose((th - t0) / scale, 0.0, atol=1e-6)
    assert -2.0 * m.log_likelihood(th) - lk.lhood0 < 1e-8
    np.testing.assert_allclose(lk.source_fluxes, [s.total_flux() for s in toy["src"]], rtol=1e-8)
    out = lk._light.sources_at(dict(zip(m.param_names, th)))
    np.testing.assert_allclose([s.mag for s in out], [s.mag for s in toy["src"]], atol=1e-8)


def _fisher_cov(model, lk, theta, steps):
    """Gauss-Newton covariance ``(J'J)^-1`` of the (profile) residuals by central differences."""
    cols = []
    for i, h in enumerate(steps):
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        cols.append((_residuals(model, lk, tp) - _residuals(model, lk, tm)) / (2.0 * h))
    J = np.array(cols).T
    return np.linalg.inv(J.T @ J)


def test_free_sources_widen_the_lens_posterior(toy):
    """Fisher matrix at the optimum (noise-free data, Gauss-Newton with the solved fluxes): the
    lens parameters' marginal widths with free sources are at least those with fixed sources,
    and the source freedom widens at least one of them markedly."""
    steps_lens = np.array([1e-4, 1e-4, 1e-5, 1e-3, 1e-2])
    fixed = Pixelated(toy["image"], toy["src"], subsample=2, method="full")
    mf = Model(toy["mass"], [fixed], toy["priors"])
    cov_fixed = _fisher_cov(mf, fixed, mf.theta_from(toy["truth"]), steps_lens)
    m, lk = _free_model(toy)
    steps = np.concatenate([steps_lens, [1e-5, 1e-5, 1e-5, 1e-4, 1e-5, 1e-3] * 2])
    cov_free = _fisher_cov(m, lk, m.theta_from(toy["truth"]), steps)
    sd_fixed = np.sqrt(np.diag(cov_fixed))
    sd_free = np.sqrt(np.diag(cov_free))[:len(LENS)]
    ratio = sd_free / sd_fixed
    assert np.all(ratio >= 1.0 - 1e-6), ratio
    assert ratio.max() > 1.5, ratio


# -- errors ----------------------------------------------------------------------------------
def test_bad_free_sources(toy):
    img, src = toy["image"], toy["src"]
    with pytest.raises(ValueError, match="unknown source parameter.*source3.x"):
        Pixelated(img, src, free_sources=["source3.x"])
    with pytest.raises(ValueError, match="unknown source parameter.*source1.mag"):
        Pixelated(img, src, free_sources=["source1.mag"])
    with pytest.raises(TypeError, match="free_sources"):
        Pixelated(img, src, free_sources="source1.x")
    assert Pixelated(img, src, free_sources=True).method == "fast"
    with pytest.raises(ValueError, match="not free"):
        Pixelated(img, src, free_sources=["source1.x"], source_priors={"source1.y": Uniform(0, 1)})
    with pytest.raises(ValueError, match="source_priors given with free_sources=False"):
        Pixelated(img, src, source_priors={"source1.y": Uniform(0, 1)})
    with pytest.raises(ValueError, match="source1.q.*domain"):
        Pixelated(img, src, free_sources=["source1.q"], source_priors={"source1.q": Uniform(0.5, 1.5)})
    with pytest.raises(ValueError, match="source1.r_eff.*domain"):
        Pixelated(img, src, free_sources=True, source_priors={"source1.r_eff": Uniform(0.0, 1.0)})
    with pytest.raises(TypeError, match="source1.x.*Prior"):
        Pixelated(img, src, free_sources=True, source_priors={"source1.x": (0, 1)})


def test_outside_the_domain_is_minus_inf(toy):
    """A Model prior reaching q > 1 (allowed by the Model): log_likelihood is -inf there."""
    lk = Pixelated(toy["image"], toy["src"], subsample=2, free_sources=["source1.q"])
    m = Model(toy["mass"], [lk], {"source1.q": curling.Normal(0.7, 0.5)})
    assert m.log_likelihood([1.2]) == -math.inf
    assert m.log_likelihood([0.7]) > -math.inf


# -- the pipeline: curling fit --free-sources and the report ----------------------------------
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from curling.cli import main
    run = tmp_path_factory.mktemp("free") / "run"
    assert main(["simulate", "a2744", "--modelling-only", "--no-figure", "--out", str(run)]) == 0
    return run


def test_pipeline_options_and_report_text(run_dir, capsys):
    from curling.cli import main
    from curling.report import _sources_text
    from curling.runs import RunDir, build_model, start_values
    assert main(["fit", str(run_dir), "--likelihood", "source_plane", "--free-sources",
                 "--quiet"]) == 2
    assert "free_sources" in capsys.readouterr().err
    run = RunDir(str(run_dir))
    assert run.fit_dir("pixelated", "emcee", {"free_sources": True}).endswith(
        "pixelated_free_sources-emcee")
    fixed, cluster = build_model(run, "pixelated")
    free, _ = build_model(run, "pixelated", cluster, likelihood_options={"free_sources": True})
    assert free.param_names == fixed.param_names + tuple(sl.source_param_names(3))
    # the start of a fit: the input sources (the cluster's modelling sources)
    sv = start_values(free)
    src = cluster.modelling_sources
    assert sv["source2.r_eff"] == src[1].sersic().r_eff and len(sv) == 18
    assert start_values(fixed) == {}
    assert "fixed at their input values" in " ".join(v for _, v in _sources_text(fixed))
    text = " ".join(v for _, v in _sources_text(free))
    assert "18 shape parameter(s)" in text and "fluxes solved linearly" in text


@pytest.mark.slow
def test_fit_and_report_with_free_sources(run_dir):
    """curling fit --likelihood pixelated --free-sources (a tiny chain) and curling report."""
    import json

    from curling.cli import main
    args = ["fit", str(run_dir), "--likelihood", "pixelated", "--free-sources", "--nwalkers",
            "56", "--nsteps", "12", "--burn", "2", "--quiet"]
    assert main(args) == 0
    d = run_dir / "fits" / "pixelated_free_sources-emcee"
    meta = json.loads((d / "fit.json").read_text())
    assert meta["likelihood_options"] == {"free_sources": True}
    assert main(["report", str(run_dir), "--draws", "3"]) == 0
    summary = (run_dir / "report" / "summary.md").read_text()
    assert "fluxes solved linearly" in summary


@pytest.mark.parametrize("which", ["toy", "toy_fine"])
def test_fast_free_sources_within_tau_sigma_of_full(request, which):
    """With free sources the default (fast) render gives every pixel of the model within its
    reported bound and within tau = 1e-3 sigma of the full s x s sampling at the same solved
    fluxes (the full unit images are an independent computation), at prior draws of the lens
    and the sources; the fluxes agree with the full render's own solution."""
    from curling.likelihoods._source_light import unit_images
    toy = request.getfixturevalue(which)
    m, lk = _free_model(toy)
    mf = Model(toy["mass"], [Pixelated(toy["image"], toy["src"], subsample=2, free_sources=True,
                                       method="full")], toy["priors"])
    lkf = mf.likelihoods[0]
    assert lk.method == "fast" and lkf.method == "full"
    rng = np.random.default_rng(3)
    start = m.theta_from(toy["truth"])
    noise = toy["image"].noise.ravel()
    for _ in range(4):
        th = start + rng.normal(0, 0.02, start.size) * np.maximum(np.abs(start), 0.5)
        p = dict(zip(m.param_names, th))
        st = State(p, m._dls_fixed, m.fast.packs(p), m.fast)
        fast = lk.model_image(st).ravel()
        bound = lk.last_bound.ravel()
        a = lk.source_fluxes
        T = unit_images(lkf, st, lkf._light.unit_packs(p))
        full = a @ T
        d = np.abs(fast - full)
        assert np.all(d <= bound * (1 + 1e-9) + 1e-14)
        assert np.all(bound <= 1e-3 * noise * (1 + 1e-9))
        if which == "toy_fine":  # not all exact: the bound is at work
            assert np.count_nonzero(bound) > 100
        lkf.model_image(st)
        np.testing.assert_allclose(lkf.source_fluxes, a, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize("low, patch_max", [(0.02, None), (0.9, None), (0.9, 1.0)])
def test_fast_free_sources_when_the_flux_guess_is_low(toy_fine, low, patch_max, monkeypatch):
    """Flux guesses below the solved fluxes: the render's bound no longer covers the solved
    model everywhere, so those pixels take the exact sampling (a few) or the sum is rendered
    again at grown guesses (many) and the fluxes are solved again; the result is still within
    its bound and within tau sigma of the full sampling."""
    from curling.likelihoods import _source_light
    from curling.likelihoods._source_light import unit_images
    if patch_max is not None:  # every failing pixel patched, none rendered again
        monkeypatch.setattr(_source_light, "PATCH_MAX", patch_max)
    m, lk = _free_model(toy_fine)
    toy = toy_fine
    mf = Model(toy["mass"], [Pixelated(toy["image"], toy["src"], subsample=2, free_sources=True,
                                       method="full")], toy["priors"])
    lkf = mf.likelihoods[0]
    p = dict(zip(m.param_names, m.theta_from(toy_fine["truth"])))
    st = State(p, m._dls_fixed, m.fast.packs(p), m.fast)
    lk.model_image(st)
    a0 = lk.source_fluxes.copy()
    lk._light.flux_guess[:] = low * a0
    fast = lk.model_image(st).ravel()
    light = lk._light
    # far too low: rendered again at grown guesses; a little low: a few pixels patched (or again)
    if patch_max is not None:
        assert light.last_n_patched > 0 and light.last_n_renders == 1
    else:
        assert light.last_n_renders > 1 if low < 0.1 else (light.last_n_patched > 0
                                                           or light.last_n_renders > 1)
    assert np.all(lk._light.flux_guess >= a0)  # the next guesses: past the solved fluxes
    bound = lk.last_bound.ravel()
    full = lk.source_fluxes @ unit_images(lkf, st, lkf._light.unit_packs(p))
    noise = toy_fine["image"].noise.ravel()
    assert np.all(np.abs(fast - full) <= bound * (1 + 1e-9) + 1e-14)
    assert np.all(bound <= 1e-3 * noise * (1 + 1e-9))
    lkf.model_image(st)
    np.testing.assert_allclose(lk.source_fluxes, lkf.source_fluxes, rtol=1e-4, atol=1e-9)
