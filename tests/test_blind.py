"""Fits as a user runs them: the staged blind search (curling.search), the convergence verdict
(curling.convergence) and run directories whose fits never read truth.json."""
import math
import os
import time
import warnings

import numpy as np
import pytest
from toy_models import Gauss2D

from curling.convergence import ConvergenceWarning, convergence_verdict
from curling.samplers.emcee import EmceeSampler
from curling.search import search


# -- the staged search ---------------------------------------------------------------------
class TwoModes:
    """A 3-D posterior on the box [-10, 10]^3 with a broad local mode at (-4, -4, -4) (sigma 3)
    that holds most of the prior mass and a narrow (sigma 0.7), higher global mode at
    (5, 2, -3)."""

    param_names = ("a", "b", "c")
    ndim = 3
    glob = np.array([5.0, 2.0, -3.0])
    loc = np.array([-4.0, -4.0, -4.0])

    def __init__(self):
        self.ncall = 0

    def log_prior(self, t):
        t = np.asarray(t, float)
        return -3 * math.log(20.0) if np.all(np.abs(t) <= 10) else -math.inf

    def log_likelihood(self, t):
        self.ncall += 1
        t = np.asarray(t, float)
        g = 0.0 - 0.5 * np.sum((t - self.glob) ** 2) / 0.7 ** 2
        b = -5.0 - 0.5 * np.sum((t - self.loc) ** 2) / 3.0 ** 2
        return float(np.logaddexp(g, b))

    def log_prob(self, t):
        lp = self.log_prior(t)
        return lp if lp == -math.inf else lp + self.log_likelihood(t)

    def prior_transform(self, u):
        return -10.0 + 20.0 * np.asarray(u, float)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_finds_the_global_mode_in_bounded_calls(seed):
    m = TwoModes()
    found = search(m, seed=seed, out=None)
    # the global mode is the analytic maximum (5, 2, -3); its curvature gives sigma = 0.7
    assert np.allclose(found.theta, m.glob, atol=1e-3), found.theta
    assert found.ncall == m.ncall and found.ncall < 20000
    assert np.allclose(np.sqrt(np.diag(found.cov)), 0.7, rtol=0.05)
    w = found.walkers(16, m, seed=seed)
    assert w.shape == (16, 3) and np.all(np.abs(w - m.glob) < 5 * 0.7)


def test_search_is_seeded():
    a = search(TwoModes(), seed=4, out=None)
    b = search(TwoModes(), seed=4, out=None)
    assert np.array_equal(a.theta, b.theta) and a.ncall == b.ncall


def test_search_image_plane_from_the_source_plane_presearch():
    """A small lens: image-plane target, -inf for most prior draws; the presearch on the
    source plane leads to the exact input model (noise-free images: chi2 = 0 there)."""
    from curling import DPIE, Family, Images, MassModel, Model, Uniform
    lens = MassModel([DPIE("h", 0.0, 0.0, 0.3, 20.0, 2.0, 300.0, 1000.0)], z_lens=0.3)
    fams = []
    for k, (bx, by, z) in enumerate([(0.6, 0.3, 2.0), (-0.4, 0.8, 3.0)]):
        f = lens.images(bx, by, z_s=z)
        fams.append(Family(str(k + 1), z, f.x, f.y, 0.05))
    images = Images(fams)
    free = {"h.x": Uniform(-3.0, 3.0), "h.y": Uniform(-3.0, 3.0),
            "h.sigma": Uniform(600.0, 1400.0), "h.r_core": Uniform(0.5, 6.0)}
    target = Model(lens, ("image_plane", {"images": images}), free)
    pre = Model(lens, ("source_plane", {"images": images}), free)
    truth = np.array([0.0, 0.0, 1000.0, 2.0])
    draws = [target.log_prob(target.prior_transform(u))
             for u in np.random.default_rng(0).random((200, 4))]
    assert np.mean(~np.isfinite(draws)) > 0.1          # prior draws that lose an image
    found = search(target, presearch=pre, seed=1, out=None)
    assert found.log_prob >= target.log_prob(truth) - 1e-3
    assert np.allclose(found.theta, truth, rtol=1e-3, atol=2e-3), found.theta
    assert [s["name"] for s in found.stages] == ["draws", "global", "local", "target",
                                                 "curvature"]


def test_search_pixelated_through_the_image_plane(seed=1):
    """A small lens, the pixelated target (a noise-free 48 x 48 image of two Sérsic sources:
    chi2 = 0 at the input model, its global optimum) reached from the priors through the chain
    source plane -> image plane (positions with 0.1" noise: their optimum is off the input) ->
    pixels, in a bounded number of calls."""
    from curling import DPIE, Family, Images, MassModel, Model, PixelImage, Sersic, Uniform
    from curling.likelihoods.base import State
    from curling.likelihoods.pixelated import Pixelated
    lens = MassModel([DPIE("halo1", 0.0, 0.0, 0.3, 20.0, 2.0, 300.0, 600.0)], 0.3)
    src = [Sersic(0.4, 0.3, 23.0, 0.5, 1.5, 0.7, 30.0, 2.0),
           Sersic(-0.8, 0.5, 23.5, 0.4, 1.0, 0.6, -40.0, 3.0)]
    noise = np.full((48, 48), 0.02)
    lk0 = Pixelated(PixelImage(np.zeros((48, 48)), noise, 0.375), src, subsample=2,
                    method="full")
    m0 = Model(lens, [lk0], {})
    data = lk0.model_image(State({}, m0._dls_fixed, m0.fast.packs({}), m0.fast))
    rng = np.random.default_rng(3)
    fams = []
    for k, s in enumerate(src):
        f = lens.images(s.x, s.y, z_s=s.z)
        fams.append(Family(str(k + 1), s.z, f.x + 0.1 * rng.standard_normal(f.x.size),
                           f.y + 0.1 * rng.standard_normal(f.x.size), 0.1))
    images = Images(fams)
    free = {"halo1.x": Uniform(-3, 3), "halo1.y": Uniform(-3, 3), "halo1.e": Uniform(0, 0.9),
            "halo1.theta": Uniform(-30, 70), "halo1.sigma": Uniform(300, 900)}
    pix = Model(lens, [Pixelated(PixelImage(data, noise, 0.375), src, subsample=2)], free)
    ip = Model(lens, ("image_plane", {"images": images}), free)
    sp = Model(lens, ("source_plane", {"images": images}), free)
    truth = np.array([0.0, 0.0, 0.3, 20.0, 600.0])
    found = search(pix, presearch=[sp, ip], seed=seed, out=None)
    # chi2 = 0 at the input: no point is more probable
    assert found.log_prob >= pix.log_prob(truth) - 1e-6
    assert np.allclose(found.theta, truth, rtol=1e-4, atol=1e-4), found.theta
    # the point optima are off the input (the positions' noise): the pixels moved the mode
    ip_mode = search(ip, presearch=sp, seed=seed, out=None).theta
    assert np.max(np.abs(ip_mode - truth)[:2]) > 0.01, ip_mode
    st = {s["name"]: s["ncall"] for s in found.stages}
    assert list(st) == ["draws", "global", "local", "intermediate", "target", "curvature"]
    assert st["target"] + st["curvature"] < 3000 and found.ncall < 15000, st
    with pytest.raises(TypeError, match="non-empty sequence"):
        search(pix, presearch=[], out=None)


def test_fit_presearch_chain_per_likelihood():
    """``curling fit --start search`` climbs what the likelihood classes declare: the pixels
    through the image plane, the image plane from the source plane, the source plane alone."""
    from curling.runs import _presearch_names
    assert _presearch_names("pixelated") == ["source_plane", "image_plane"]
    assert _presearch_names("image_plane") == ["source_plane"]
    assert _presearch_names("source_plane") == []
    assert _presearch_names(["image_plane", "pixelated"]) == ["source_plane"]


def test_search_refuses_a_model_that_is_never_finite():
    class Never(TwoModes):
        def log_likelihood(self, t):
            return -math.inf
    with pytest.raises(ValueError, match="-inf at all"):
        search(Never(), seed=0, ndraw=50, out=None)


# -- the convergence verdict -----------------------------------------------------------------
def ar1(nsteps, nwalkers, ndim, phi, seed=0):
    """AR(1) chains x_t = phi x_{t-1} + sqrt(1 - phi^2) e_t: unit variance, integrated
    autocorrelation time tau = (1 + phi) / (1 - phi)."""
    rng = np.random.default_rng(seed)
    x = np.empty((nsteps, nwalkers, ndim))
    x[0] = rng.standard_normal((nwalkers, ndim))
    s = math.sqrt(1 - phi ** 2)
    for t in range(1, nsteps):
        x[t] = phi * x[t - 1] + s * rng.standard_normal((nwalkers, ndim))
    return x


def test_verdict_on_ar1_chains():
    phi = 0.8
    tau = (1 + phi) / (1 - phi)            # 9 steps
    x = ar1(6000, 16, 2, phi)
    half = convergence_verdict(x[:3000], None)
    before = convergence_verdict(x[:5000], None)["tau"]
    full = convergence_verdict(x, previous_tau=before)
    assert full["converged"] and full["verdict"].startswith("converged")
    assert np.all(np.abs(np.array(full["tau"]) - tau) / tau < 0.15)    # the estimated tau
    assert not half["converged"] and "not yet stable" in half["verdict"]
    short = convergence_verdict(x[:200], previous_tau=np.full(2, tau))
    assert not short["converged"] and "tau long" in short["verdict"]
    moved = convergence_verdict(x, previous_tau=np.full(2, 1.5 * tau))
    assert not moved["converged"] and "changed by" in moved["verdict"]


def test_integrated_time_is_emcees_estimator_and_thins_to_the_analytic_tau():
    import emcee

    from curling.convergence import integrated_time
    x = ar1(3000, 10, 3, 0.9, seed=4)
    x[:, :, 2] = 3.0 * x[:, :, 2] + 1.0           # tau does not depend on the scale
    ref = emcee.autocorr.integrated_time(x, tol=0)
    assert np.allclose(integrated_time(x), ref, rtol=1e-10, atol=0)
    # a long chain thinned by k = 10: tau = (1 + phi) / (1 - phi) = 199 steps of the chain
    phi = 0.99
    y = ar1(40000, 12, 2, phi, seed=5)
    thin = integrated_time(y, max_rows=4000)
    assert np.all(np.abs(thin - (1 + phi) / (1 - phi)) / ((1 + phi) / (1 - phi)) < 0.15), thin
    with pytest.raises(ValueError, match="max_rows"):
        integrated_time(y, max_rows=1)


def test_verdict_flags_stuck_walkers():
    x = ar1(3000, 12, 2, 0.5)
    x[:, 3] = x[0, 3]                       # walker 3 never moves
    v = convergence_verdict(x, previous_tau=np.full(2, 3.0))
    assert not v["converged"] and v["stuck_walkers"] == [3] and "stuck" in v["verdict"]


@pytest.mark.parametrize("moves", [None, "de"])
def test_emcee_runs_until_converged_and_resumes(tmp_path, moves):
    g = Gauss2D()
    kw = dict(nwalkers=16, nsteps=20000, seed=3, progress=False, converge=True, check_every=200,
              start=np.array([1.0, -2.0]), init_scale=0.5, moves=moves)
    res = EmceeSampler(**kw).run(g)
    n = res.diagnostics["stopped_at"]
    assert res.converged and n < 20000 and n % 200 == 0
    assert res.diagnostics["n_tau"] >= 50 and res.verdict.startswith("converged")
    assert res.chain.shape[0] == n - round(0.3 * n)
    # interrupted at step 500, resumed: the same chain and the same stop
    ck = str(tmp_path / "c.h5")

    def stop(it, state):
        if it == 500:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        EmceeSampler(**kw, checkpoint=ck, callback=stop).run(g)
    again = EmceeSampler(**kw, checkpoint=ck).run(g)
    assert np.array_equal(again.samples, res.samples)
    assert again.diagnostics["checks"] == res.diagnostics["checks"]
    # the checks are spaced by check_every and by 5 % of the chain
    steps = [h["step"] for h in res.diagnostics["checks"]]
    assert all(b - a >= 200 and b >= 1.05 * a for a, b in zip(steps, steps[1:]))
    assert res.diagnostics["stopped_by"] == "converged"
    with pytest.raises(ValueError, match="moves must be one of"):
        EmceeSampler(moves="snooker")


def test_emcee_time_budget_stops_and_resumes_to_the_same_chain(tmp_path):
    g = Gauss2D()
    kw = dict(nwalkers=8, nsteps=400, seed=2, progress=False, converge=True,
              start=np.array([1.0, -2.0]), init_scale=0.5, tau_factor=1e6)
    full = EmceeSampler(**kw).run(g)
    ck = str(tmp_path / "b.h5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cut = EmceeSampler(**kw, checkpoint=ck, max_seconds=1e-9).run(g)
    d = cut.diagnostics
    assert d["stopped_at"] == 1 and d["stopped_by"] == "max_seconds"
    assert not cut.converged and "time budget" in cut.verdict
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = EmceeSampler(**kw, checkpoint=ck).run(g)
    assert again.diagnostics["stopped_by"] == "nsteps" == full.diagnostics["stopped_by"]
    assert np.array_equal(again.samples, full.samples)
    with pytest.raises(ValueError, match="max_seconds"):
        EmceeSampler(max_seconds=0)


def test_emcee_at_the_step_limit_says_unconverged():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = EmceeSampler(nwalkers=8, nsteps=300, seed=1, progress=False, converge=True,
                           start=np.array([1.0, -2.0])).run(Gauss2D())
    assert res.converged is False and res.verdict.startswith("unconverged")
    assert res.diagnostics["stopped_at"] == 300
    assert any(issubclass(w.category, ConvergenceWarning) for w in rec)


# -- run directories: the fit never reads the truth --------------------------------------------
def test_fit_without_truth_json_is_the_same_fit(tmp_path):
    from curling.cli import main
    from curling.results import Results
    from curling.runs import RunDir
    run = tmp_path / "run"
    assert main(["simulate", "macs1206", "--modelling-only", "--no-figure", "--out", str(run),
                 "--seed", "2"]) == 0
    assert {"model.json", "model.par", "truth.json"} <= set(os.listdir(run))
    args = ["fit", str(run), "--likelihood", "source_plane", "--nwalkers", "20", "--nsteps",
            "8", "--burn", "2", "--seed", "5", "--quiet"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(args) == 0
        a = Results.load(run / "fits" / "source_plane-emcee" / "results.h5")
        for f in ("fits", "truth.json"):
            p = run / f
            if p.is_dir():
                import shutil
                shutil.rmtree(p)
            else:
                p.unlink()
        assert not RunDir(run).has_truth
        assert main(args) == 0
    b = Results.load(run / "fits" / "source_plane-emcee" / "results.h5")
    assert np.array_equal(a.samples, b.samples) and np.array_equal(a.log_prob, b.log_prob)
    # the model file holds the priors; each start is the prior's median
    mf = RunDir(run).model_file()
    for name, p in mf.priors().items():
        assert mf.start[name] == p.transform(0.5)
    with pytest.raises(ValueError, match="no truth.json"):
        RunDir(run).truth
    assert main(["fit", str(run), "--start", "truth", "--quiet"]) == 2


# -- slow: blind fits of mock clusters --------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("cluster", ["a2744", "macs1206"])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("likelihood", ["source_plane", "image_plane"])
def test_blind_fit_recovers_the_input(tmp_path, cluster, seed, likelihood):
    """A fit as a user runs it (blind search, emcee until converged, truth.json removed)
    recovers every free parameter within 3 sigma of the input value and reports converged."""
    from curling.clusters import load
    from curling.runs import fit
    c = load(cluster, seed=seed)
    c.save(tmp_path, figure=False, all_sources=False)
    truth = c.truth["params"]
    os.unlink(tmp_path / "truth.json")
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res, _ = fit(tmp_path, likelihood, "emcee", None, seed=seed, progress=False)
    med, lo, hi = res.quantiles([0.5, 0.16, 0.84])
    sig = 0.5 * (hi - lo)
    pulls = {n: abs(med[j] - truth[n]) / sig[j] for j, n in enumerate(res.param_names)}
    worst = max(pulls, key=pulls.get)
    d = res.diagnostics
    print(f"\n{cluster} seed {seed} {likelihood}: converged {res.converged}, "
          f"{d['n_tau']:.1f} tau (tau max {max(d['tau']):.0f} steps), stopped at "
          f"{d['stopped_at']} steps, {time.perf_counter() - t0:.0f} s (load "
          f"{os.getloadavg()[0]:.1f}), worst pull {pulls[worst]:.2f} ({worst})")
    assert res.converged, res.verdict
    for j, name in enumerate(res.param_names):
        assert abs(med[j] - truth[name]) < 3 * sig[j], (name, med[j], sig[j], truth[name])


def test_dynesty_verdict():
    from curling.samplers.dynesty import DynestySampler
    ok = DynestySampler(nlive=50, seed=1, progress=False, dlogz=0.5).run(Gauss2D())
    assert ok.converged and ok.verdict.startswith("converged")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        short = DynestySampler(nlive=50, seed=1, progress=False, maxiter=100).run(Gauss2D())
    assert short.converged is False and "maxiter" in short.verdict
