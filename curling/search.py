"""A blind start: a staged search of the posterior's mode from the priors alone (docs/sampling.md).

A modeller does not know the answer, and the image-plane likelihood is ``-inf`` for almost every
prior draw (a draw that loses an observed image). :func:`search` finds the mode in stages:

1. **draws**: ``ndraw`` prior draws ranked on a *presearch* model whose likelihood is finite
   almost everywhere (the source-plane chi2 of the same images: an image is never lost there);
2. **global**: differential evolution (Storn & Price 1997; ``scipy.optimize.
   differential_evolution``) on the presearch posterior inside the prior bounds, its population
   started from the best draws;
3. **local**: Nelder-Mead (adaptive simplex) on the presearch posterior from the global best;
   with ``ftol`` every Nelder-Mead run of the search stops when ``log_prob`` varies by less
   than ``ftol`` (log-probability units) over its simplex, and restarts from its best point
   with a fresh simplex while a run gains more than ``ftol``;
4. **intermediate** (one stage per further presearch model, e.g. the image-plane likelihood
   of the same images before a pixelated fit): Nelder-Mead restarts on that model's posterior
   from the best points of the stage before where it is finite;
5. **target**: Nelder-Mead restarts on the requested model's own posterior, from the best
   points of the stage before where it is finite (skipped when the model is the presearch);
6. **curvature**: the Hessian of ``log_prob`` at the mode by central finite differences in
   prior-scaled coordinates; its inverse (eigenvalues bounded) is the covariance from which
   :meth:`SearchResult.walkers` draws the starting positions of MCMC walkers.

Everything is serial and seeded: the result depends on ``seed`` only, never on the number of
processes that later sample the model. Progress lines (``out``) are printed at least every
``every`` seconds with the elapsed time and a bound on what remains.

::

    from curling.search import search
    found = search(model, presearch=source_plane_model, seed=1)
    res = model.sample("emcee", start=found.walkers(32, model, seed=1))

A narrow posterior whose mode the cheap presearch does not locate well (the pixelated
likelihood: its mode lies tens of image-plane curvature widths from the source-plane or
image-plane optimum, inside a basin far narrower than the prior) is reached through a chain of
presearch models, cheapest first (docs/sampling.md, "The pixelated likelihood")::

    found = search(pixelated_model, presearch=[source_plane_model, image_plane_model], seed=1)
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ._validate import check_model, positive_int, resolve_seed
from .optimize import prior_bounds

__all__ = ["search", "SearchResult", "SearchError"]

_OWNER = "search"
#: finite stand-in for -log_prob = +inf
_BIG = 1e100


class SearchError(ValueError):
    """The staged search found no point where the model's log-probability is finite."""


@dataclasses.dataclass(frozen=True, eq=False)
class SearchResult:
    """The result of :func:`search`.

    Attributes
    ----------
    param_names : tuple of str
    theta : ndarray (ndim,)
        The best point found (parameters' own units).
    log_prob : float
        The model's ``log_prob(theta)``.
    cov : ndarray (ndim, ndim)
        Covariance of the walkers' start (inverse of minus the Hessian at ``theta``, its
        eigenvalues bounded by ``(1e-6 w)^2`` and ``(0.1 w)^2`` for the prior scale ``w``).
    stages : list of dict
        Per stage: ``name``, ``ncall`` (log-probability calls), ``seconds`` and ``log_prob`` (the
        best value at the end of the stage, on the stage's model).
    ncall : int
        All log-probability calls (presearch and model).
    seconds : float
        Wall time of the search.
    seed : int
    """

    param_names: tuple
    theta: np.ndarray
    log_prob: float
    cov: np.ndarray
    stages: list
    ncall: int
    seconds: float
    seed: int

    @property
    def best_fit(self) -> dict:
        """The mode as a dict name -> value."""
        return dict(zip(self.param_names, self.theta.tolist()))

    def walkers(self, nwalkers: int, model: Any, seed: int = 0, scale: float = 1.0,
                max_draws: int = 100) -> np.ndarray:
        """``nwalkers`` starting positions drawn from ``N(theta, scale^2 cov)``, all with finite
        ``log_prob`` (points outside are redrawn; after ``max_draws`` rounds the remaining ones
        shrink towards ``theta``).

        Parameters
        ----------
        nwalkers : int
            Number of walkers (>= 2).
        model : Model
            The model the search ran on (for the check of the support).
        seed : int
            Seed of the draws.
        scale : float
            Multiplies the standard deviations (default 1: the local curvature).
        max_draws : int
            Rounds of redraws before shrinking.

        Returns
        -------
        ndarray (nwalkers, ndim)
        """
        nwalkers = positive_int("nwalkers", nwalkers, "SearchResult.walkers", 2)
        if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
            raise ValueError(f"SearchResult.walkers: scale must be a finite float > 0, got "
                             f"{scale!r}")
        rng = np.random.default_rng([resolve_seed(seed, "SearchResult.walkers"), 7])
        ndim = self.theta.size
        w, v = np.linalg.eigh(self.cov)
        root = v * np.sqrt(np.maximum(w, 0.0))
        out = np.empty((nwalkers, ndim))
        todo = np.arange(nwalkers)
        shrink = 1.0
        for k in range(4 * max_draws):
            if k >= max_draws:
                shrink *= 0.7
            z = rng.standard_normal((todo.size, ndim))
            out[todo] = self.theta + shrink * scale * z @ root.T
            ok = np.array([model.log_prob(p) > -math.inf for p in out[todo]], dtype=bool)
            todo = todo[~ok]
            if todo.size == 0:
                return out
        raise SearchError(f"SearchResult.walkers: {todo.size} of {nwalkers} walkers have "
                          f"log_prob = -inf around the mode after {4 * max_draws} rounds")


class _Progress:
    """Progress lines at most every ``every`` seconds (and at each stage's end)."""

    def __init__(self, out, every, nstage):
        self.out = out
        self.every = every
        self.nstage = nstage
        self.t0 = time.perf_counter()
        self.last = -math.inf

    def line(self, k, name, text, fraction=None, force=False):
        if self.out is None:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.every:
            return
        self.last = now
        el = now - self.t0
        left = ""
        if fraction is not None and 0 < fraction < 1:
            left = f", stage ends in <= {self._ts(self._stage_el(now) * (1 - fraction) / fraction)}"
        self.out(f"search {k}/{self.nstage} {name}: {text} [{self._ts(el)} elapsed{left}]")

    def start_stage(self):
        self.ts = time.perf_counter()

    def _stage_el(self, now):
        return now - self.ts

    @staticmethod
    def _ts(s):
        return f"{s:.1f} s" if s < 120 else f"{s / 60:.1f} min"


class _Counted:
    """``-log_prob`` of a model with a call counter (``_BIG`` outside the support)."""

    def __init__(self, model, names, fill):
        self.model = model
        self.ncall = 0
        # positions of the search's parameters in this model's theta, and the fill values of
        # the parameters the search does not vary
        self.idx = [names.index(n) if n in names else -1 for n in model.param_names]
        self.fill = np.asarray(fill, dtype=float)

    def theta(self, x):
        t = self.fill.copy()
        for j, i in enumerate(self.idx):
            if i >= 0:
                t[j] = x[i]
        return t

    def lp(self, x):
        self.ncall += 1
        v = float(self.model.log_prob(self.theta(x)))
        return v

    def __call__(self, x):
        v = self.lp(x)
        return -v if v > -math.inf else _BIG


def _bounds(model):
    b = prior_bounds(model)
    ndim = b.shape[0]
    lo = np.asarray(model.prior_transform(np.full(ndim, 1e-3)), dtype=float)
    hi = np.asarray(model.prior_transform(np.full(ndim, 1.0 - 1e-3)), dtype=float)
    b = b.copy()
    b[~np.isfinite(b[:, 0]), 0] = lo[~np.isfinite(b[:, 0])]
    b[~np.isfinite(b[:, 1]), 1] = hi[~np.isfinite(b[:, 1])]
    return b


def search(model: Any, presearch: Any = None, *, seed: int = 0, ndraw: int | None = None,
           popsize: int = 10, maxiter: int = 150, local_maxiter: int | None = None,
           restarts: int = 1, target_maxiter: int | None = None, ftol: float | None = None,
           out: Callable[[str], Any] | None = print,
           every: float = 2.0) -> SearchResult:
    """Find the posterior mode of ``model`` from its priors alone (the staged search of the
    module docstring).

    Parameters
    ----------
    model : Model
        The model to start (``log_prob``, ``prior_transform``, ``param_names``).
    presearch : Model or sequence of Model, optional
        A model of the same parameters (by name) whose likelihood is finite almost everywhere,
        used by the first three stages, e.g. the source-plane likelihood of the same images.
        A sequence (cheapest first): its first model runs the first three stages, each further
        one an intermediate Nelder-Mead stage (e.g. ``[source_plane, image_plane]`` before a
        pixelated fit). Default: ``model`` itself (then the target stage is skipped).
    seed : int
        Seeds every stage (the result depends on it only).
    ndraw : int, optional
        Prior draws of stage 1 (default ``max(2000, 200 * ndim)``).
    popsize : int
        Differential evolution's population per parameter (default 10).
    maxiter : int
        Generations of differential evolution at most (default 150).
    local_maxiter : int, optional
        Nelder-Mead iterations per local run (default ``400 * ndim``).
    restarts : int
        Nelder-Mead runs of the intermediate and target stages, from the best distinct points of
        the stage before where the stage's model is finite (default 1: on the mock clusters more
        runs ended at the same mode).
    target_maxiter : int, optional
        Nelder-Mead iterations per run of the target stage (default ``local_maxiter``; the
        intermediate stages use ``local_maxiter``): a budget for an expensive likelihood (the
        pixelated one costs 15-30 ms a call); the sampler's burn-in finishes the climb.
    ftol : float, optional
        A stopping rule of every Nelder-Mead run in ``log_prob`` units (``curling fit`` uses
        0.01): a run stops when ``log_prob`` varies by less than ``ftol`` over its simplex, and
        restarts from its best point with a fresh simplex while a run gains more than ``ftol``,
        within ``2 * local_maxiter`` (``2 * target_maxiter``) iterations. The tolerance is
        absolute: a pixelated likelihood at ``log_prob ~ 3e5`` stops within it as a
        source-plane one at ``~10`` does, and the end point is within about ``ftol`` of the
        local maximum. Default None: ``xatol = fatol = 1e-7`` (in the parameters' units and in
        ``log_prob``), at most two runs of the budget each; it polishes a mode to 1e-7 but at
        ``log_prob ~ 3e5`` it is never met and spends the whole budget.
    out : callable(str), optional
        Where progress lines go (default ``print``); None is quiet.
    every : float
        Seconds between progress lines at most (default 2).

    Returns
    -------
    SearchResult

    Raises
    ------
    SearchError
        When the model's ``log_prob`` is ``-inf`` at every point the presearch proposes.
    TypeError
        When ``presearch`` is neither a model nor a non-empty sequence of models.
    """
    from scipy import optimize

    names, ndim = check_model(model, need=("log_prob", "prior_transform"))
    chain = _presearch_chain(presearch, model)
    pre = chain[0]
    pnames, pdim = check_model(pre, need=("log_prob", "prior_transform"))
    for m in chain[1:]:
        check_model(m, need=("log_prob", "prior_transform"))
    seed = resolve_seed(seed, _OWNER)
    ndraw = positive_int("ndraw", ndraw, _OWNER, 1, allow_none=True) or max(2000, 200 * pdim)
    popsize = positive_int("popsize", popsize, _OWNER, 2)
    maxiter = positive_int("maxiter", maxiter, _OWNER, 1)
    local_maxiter = positive_int("local_maxiter", local_maxiter, _OWNER, 1,
                                 allow_none=True) or 400 * pdim
    restarts = positive_int("restarts", restarts, _OWNER, 1)
    target_maxiter = positive_int("target_maxiter", target_maxiter, _OWNER, 1,
                                  allow_none=True) or local_maxiter
    if ftol is not None and not (isinstance(ftol, (int, float)) and not isinstance(ftol, bool)
                                 and math.isfinite(ftol) and ftol > 0):
        raise ValueError(f"{_OWNER}: ftol must be a finite float > 0 (log_prob units) or None, "
                         f"got {ftol!r}")
    same = pre is model
    # the climbs after the presearch's own three stages: the intermediate models, then the target
    climbs = [(m, "intermediate", local_maxiter) for m in chain[1:]]
    if not same:
        climbs.append((model, "target", target_maxiter))
    nstage = 4 + len(climbs)
    prog = _Progress(out, float(every), nstage)
    t_all = time.perf_counter()
    stages = []
    fill_model = np.asarray(model.prior_transform(np.full(ndim, 0.5)), dtype=float)
    f_pre = _Counted(pre, list(pnames), np.asarray(pre.prior_transform(np.full(pdim, 0.5))))
    bounds = _bounds(pre)

    # 1. prior draws ranked on the presearch posterior
    prog.start_stage()
    rng = np.random.default_rng([seed, 11])
    u = rng.random((ndraw, pdim))
    draws = np.empty((ndraw, pdim))
    vals = np.empty(ndraw)
    for i in range(ndraw):
        draws[i] = np.asarray(pre.prior_transform(u[i]), dtype=float)
        vals[i] = f_pre.lp(draws[i])
        prog.line(1, "prior draws", f"{i + 1}/{ndraw}, best log_prob "
                  f"{np.max(vals[:i + 1]):.4g}", (i + 1) / ndraw)
    if not np.any(np.isfinite(vals)):
        raise SearchError(f"{_OWNER}: the presearch log_prob is -inf at all {ndraw} prior draws; "
                          f"give a presearch model whose likelihood is finite where the prior is")
    order = np.argsort(-np.where(np.isfinite(vals), vals, -np.inf), kind="stable")
    _stage(stages, "draws", f_pre.ncall, prog, float(vals[order[0]]))
    prog.line(1, "prior draws", f"{ndraw} draws, best log_prob {vals[order[0]]:.4g}", force=True)

    # 2. differential evolution on the presearch posterior, started from the best draws
    prog.start_stage()
    n0 = f_pre.ncall
    npop = popsize * pdim
    # half the population: the best draws (the region of the mode); half: draws in the order
    # they came (diversity: a population of the best draws alone collapses on the first
    # basin found)
    nbest = npop // 2
    rest = np.setdiff1d(np.arange(ndraw), order[:nbest], assume_unique=True)[:npop - nbest]
    init = np.concatenate([draws[order[:nbest]], draws[rest]])
    gen = [0]

    def cb(intermediate_result=None):
        gen[0] += 1
        best = -float(intermediate_result.fun) if intermediate_result is not None else math.nan
        prog.line(2, "differential evolution", f"generation {gen[0]}/{maxiter}, best log_prob "
                  f"{best:.4g}", gen[0] / maxiter)

    de = optimize.differential_evolution(
        f_pre, [tuple(b) for b in bounds], init=init, maxiter=maxiter, popsize=popsize,
        tol=1e-6, atol=0.0, mutation=(0.5, 1.0), recombination=0.7, polish=False,
        updating="deferred", rng=np.random.default_rng([seed, 12]), callback=cb)
    pop = np.asarray(de.population, dtype=float)
    pop_f = np.asarray(de.population_energies, dtype=float)
    _stage(stages, "global", f_pre.ncall - n0, prog, -float(de.fun))
    prog.line(2, "differential evolution", f"{gen[0]} generations, best log_prob "
              f"{-float(de.fun):.4g}", force=True)

    # 3. Nelder-Mead on the presearch posterior
    prog.start_stage()
    n0 = f_pre.ncall
    x_pre, f_best = _nelder_mead(f_pre, np.asarray(de.x, dtype=float), bounds, local_maxiter,
                                 prog, 3, "local (presearch)", ftol)
    _stage(stages, "local", f_pre.ncall - n0, prog, -f_best)
    prog.line(3, "local (presearch)", f"best log_prob {-f_best:.4g}", force=True)

    # 4, 5. Nelder-Mead climbs on the intermediate models, then on the model's own posterior,
    # each from the best points of the stage before where its model is finite
    theta, lp = x_pre, -f_best
    cand_names = list(pnames)
    cands = [x_pre] + [pop[i] for i in np.argsort(pop_f, kind="stable")]
    f_model = f_pre
    k = 3
    for m, label, budget in climbs:
        k += 1
        prog.start_stage()
        mnames = list(m.param_names)
        fill = np.asarray(m.prior_transform(np.full(len(mnames), 0.5)), dtype=float)
        fm = _Counted(m, mnames, fill)
        rng = np.random.default_rng([seed, 13] if label == "target" else [seed, 13, k])
        theta, lp, nrun = _climb(fm, m, cands, cand_names, restarts, budget, prog, k, label, rng,
                                 ftol)
        _stage(stages, label, fm.ncall, prog, lp)
        prog.line(k, label, f"{nrun} run(s), best log_prob {lp:.4g}", force=True)
        # the next climb starts from this one's best, then from the presearch's population
        cands = [theta] + [_to_model(c, cand_names, mnames, fill) for c in cands[1:]]
        cand_names = mnames
        f_model = fm
    if same:
        lp = float(f_pre.lp(theta))
        stages[-1]["ncall"] += 1

    # 6. the local curvature of the model's posterior
    prog.start_stage()
    fm = f_model if not same else _Counted(model, list(names), fill_model)
    n0 = fm.ncall
    cov = _curvature_cov(fm, theta, _bounds(model))
    ncurv = fm.ncall - n0
    _stage(stages, "curvature", ncurv, prog, lp)
    prog.line(nstage, "curvature", f"{ncurv} calls", force=True)
    ncall = sum(s["ncall"] for s in stages)
    return SearchResult(param_names=tuple(names), theta=np.asarray(theta, dtype=float),
                        log_prob=float(lp), cov=cov, stages=stages, ncall=int(ncall),
                        seconds=time.perf_counter() - t_all, seed=seed)


def _presearch_chain(presearch, model):
    """The presearch models as a list (cheapest first; ``[model]`` when None)."""
    if presearch is None:
        return [model]
    if isinstance(presearch, (list, tuple)):
        chain = list(presearch)
        if not chain:
            raise TypeError(f"{_OWNER}: presearch must be a model or a non-empty sequence of "
                            f"models, got an empty {type(presearch).__name__}")
        if len(chain) > 1 and chain[-1] is model:
            chain.pop()
        return chain
    return [presearch]


def _climb(f, model, cands, cand_names, restarts, maxiter, prog, k, label, rng, ftol=None):
    """Nelder-Mead runs on ``model`` from the first ``restarts`` distinct candidates (given in
    the parameters ``cand_names``) where it is finite; the best end point and its log_prob."""
    names = list(model.param_names)
    starts = []
    for c in cands:
        t = _to_model(c, cand_names, names, f.fill)
        if any(np.allclose(t, s, rtol=0, atol=1e-9 * (1 + np.abs(s)).max()) for s in starts):
            continue
        if f.lp(t) > -math.inf:
            starts.append(t)
        if len(starts) >= restarts:
            break
    if not starts:
        starts = _rescue(f, _to_model(cands[0], cand_names, names, f.fill), model, rng)
    mb = _bounds(model)
    best_t, best_f = None, math.inf
    for r, s in enumerate(starts):
        x, fv = _nelder_mead(f, s, mb, maxiter, prog, k, f"{label}, run {r + 1}/{len(starts)}",
                             ftol)
        if fv < best_f:
            best_t, best_f = x, fv
    return best_t, -best_f, len(starts)


def _stage(stages, name, ncall, prog, lp):
    stages.append({"name": name, "ncall": int(ncall),
                   "seconds": time.perf_counter() - prog.ts, "log_prob": float(lp)})


def _to_model(x, pnames, names, fill):
    t = np.array(fill, dtype=float)
    for j, n in enumerate(names):
        if n in pnames:
            t[j] = x[list(pnames).index(n)]
    return t


def _nelder_mead(f, x0, bounds, maxiter, prog, k, name, ftol=None):
    """Adaptive Nelder-Mead inside ``bounds``, restarted from its end point with a fresh
    simplex (a simplex collapsed on a ridge restarts with a fresh one).

    With ``ftol`` (log-probability units) a run stops when the spread of ``log_prob`` over its
    simplex is below ``ftol``, and the restarts go on while a run gains more than ``ftol``, up
    to ``2 * maxiter`` iterations in all; without it each run ends at ``xatol = fatol = 1e-7``
    or after ``maxiter`` iterations, and one restart follows a run that gained.
    """
    from scipy import optimize

    it = [0]
    total = 2 * maxiter

    def cb(intermediate_result=None):
        it[0] += 1
        prog.line(k, name, f"iteration {it[0]}, log_prob "
                  f"{-float(intermediate_result.fun):.4g}", min(it[0] / total, 0.99))

    x, fv = np.asarray(x0, dtype=float), f(x0)
    if ftol is None:
        tols, runs = {"xatol": 1e-7, "fatol": 1e-7}, 2
    else:
        # the spread of -log_prob over the simplex alone decides (xatol never binds)
        tols, runs = {"xatol": math.inf, "fatol": float(ftol)}, 10 ** 6
    for _ in range(runs):
        left = maxiter if ftol is None else total - it[0]
        if left < 1:
            break
        r = optimize.minimize(f, x, method="Nelder-Mead", bounds=[tuple(b) for b in bounds],
                              callback=cb, options={"maxiter": left, "adaptive": True, **tols})
        gain = fv - float(r.fun)
        if r.fun < fv:
            x, fv = np.asarray(r.x, dtype=float), float(r.fun)
        if not gain > (0.0 if ftol is None else ftol):
            break
    return x, fv


def _rescue(f, x, model, rng, tries=400):
    """Points with finite log_prob near ``x`` (a shrinking ball in prior scale)."""
    ndim = x.size
    lo = np.asarray(model.prior_transform(np.full(ndim, 0.16)), dtype=float)
    hi = np.asarray(model.prior_transform(np.full(ndim, 0.84)), dtype=float)
    w = 0.5 * np.abs(hi - lo)
    for k in range(tries):
        s = 0.1 * 0.98 ** k
        t = x + s * w * rng.standard_normal(ndim)
        if f.lp(t) > -math.inf:
            return [t]
    raise SearchError(f"{_OWNER}: the model's log_prob is -inf at the presearch optimum "
                      f"{dict(zip(model.param_names, x.tolist()))} and at {tries} points around "
                      f"it: the presearch's mode does not reproduce the observations under the "
                      f"model's likelihood; give start positions")


def _curvature_cov(f, theta, bounds):
    """Inverse of minus the finite-difference Hessian of log_prob at ``theta`` (prior-scaled
    steps of 1e-3 of the prior width; the stencil kept inside the prior bounds), eigenvalues
    bounded to [(1e-6 w)^2, (0.1 w)^2]."""
    ndim = theta.size
    w = bounds[:, 1] - bounds[:, 0]
    h = 1e-3 * w
    # a mode on a prior bound (e.g. Omega_m at its lower limit): the stencil moves inside
    theta = np.clip(theta, bounds[:, 0] + 2 * h, bounds[:, 1] - 2 * h)
    f0 = f.lp(theta)
    H = np.zeros((ndim, ndim))

    def lp(d):
        return f.lp(theta + d)

    # a neighbour with log_prob = -inf (a lost image) mirrors the other side; a cross term
    # touching one is left out (the bounded eigenvalues take care of the rest)
    for i in range(ndim):
        e = np.zeros(ndim)
        e[i] = h[i]
        fp, fm = lp(e), lp(-e)
        if not fp > -math.inf:
            fp = fm
        if not fm > -math.inf:
            fm = fp
        H[i, i] = (fp - 2 * f0 + fm) / h[i] ** 2 if fp > -math.inf else 0.0
    for i in range(ndim):
        for j in range(i + 1, ndim):
            ei = np.zeros(ndim)
            ej = np.zeros(ndim)
            ei[i], ej[j] = h[i], h[j]
            v = (lp(ei + ej) - lp(ei - ej) - lp(-ei + ej) + lp(-ei - ej)) / (4 * h[i] * h[j])
            H[i, j] = H[j, i] = v if math.isfinite(v) else 0.0
    # in prior-scaled coordinates y = x / w: A = -H w w^T, bounded eigenvalues
    A = -H * np.outer(w, w)
    A = 0.5 * (A + A.T)
    ev, V = np.linalg.eigh(A)
    ev = np.where(np.isfinite(ev), ev, 0.0)
    var = 1.0 / np.clip(ev, 1.0 / 0.1 ** 2, 1.0 / 1e-6 ** 2)
    cov_y = (V * var) @ V.T
    return cov_y * np.outer(w, w)
