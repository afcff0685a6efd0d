"""emcee (affine-invariant ensemble MCMC) as a curling sampler plugin, with atomic checkpoints
and exact resume.

``EmceeSampler(nwalkers=100, nsteps=10000, burn=3000, seed=1).run(model)`` (the paper's
setting: :attr:`EmceeSampler.PAPER`) or ``model.sample("emcee", ...)``.

Checkpoints (``checkpoint="run.h5"``) are HDF5 files rewritten every ``checkpoint_every`` steps
through a temporary file and ``os.replace`` (emcee's own HDF5 backend writes in place at every
step; a kill mid-write could corrupt it). A checkpoint holds the chain so far, the log
probabilities, the per-walker acceptance counts, the initial state, emcee's random state, the
model's fingerprint and the chain-defining settings. Resuming continues from the last completed
step: the resumed serial chain is identical to an uninterrupted one with the same seed.

The steps are emcee's moves driven by a lean loop (``curling.samplers._ensemble``: the same
random stream as ``emcee.EnsembleSampler``, so the same chain), optionally in another space than
the parameters (``reparam``, :class:`curling.parameters.Reparametrisation`).
"""
from __future__ import annotations

import math
import os
import sys
import time
import warnings

import numpy as np

from .. import parallel
from .._files import remove_stale_temporaries
from .._stack import user_stacklevel
from .._validate import check_model, model_fingerprint, positive_int, resolve_seed
from ..parameters import Reparametrisation, default_reparam
from ..results import ConvergenceWarning, Results, convergence_diagnostics, convergence_verdict
from . import _emcee_start as _start
from ._emcee_checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_FORMAT_VERSION, check_resume, read_checkpoint
from ._emcee_checkpoint import write_checkpoint as _write_checkpoint
from ._emcee_checks import CHECK_GROWTH, TAU_ROWS, Checks, Store, due
from ._ensemble import MOVES, Ensemble, make_moves, moves_description
from .base import Sampler

__all__ = ["EmceeSampler", "read_checkpoint", "CHECKPOINT_FORMAT", "CHECKPOINT_FORMAT_VERSION",
           "MOVES", "CHECK_GROWTH", "TAU_ROWS"]

_OWNER = "EmceeSampler"

class EmceeSampler(Sampler):
    """emcee's ``EnsembleSampler`` as a plugin: ``EmceeSampler(**options).run(model)``.

    Parameters
    ----------
    nwalkers : int, optional
        Number of walkers, >= 2 * ndim (default ``max(32, 4 * ndim)``; the paper: 100).
    nsteps : int
        Total number of steps per walker, burn-in included (default 2000; the paper: 10000);
        with ``converge=True`` the step limit.
    burn : int, optional
        Steps discarded at the start (default 30 % of the chain, the paper's fraction
        3000/10000: ``round(0.3 * nsteps)``, or of the length at which a ``converge`` run
        stopped).
    converge : bool
        Run until converged (default False: exactly ``nsteps``): at multiples of ``check_every``
        steps, at least 5 % of the chain apart, the integrated autocorrelation time tau of the
        chain after burn-in is estimated (on the chain thinned to at most 4096 steps); the run
        stops when that chain is at least ``tau_factor`` tau long and every parameter's tau
        changed by less than ``tau_rtol`` (relative) since the previous check, or at
        ``nsteps``, then reported unconverged (:func:`convergence_verdict`).
    check_every : int
        Smallest spacing of the convergence checks, in steps (default 100).
    tau_factor : float
        Chain length after burn-in in units of tau required (default 50).
    tau_rtol : float
        Largest relative change of tau between two checks (default 0.03).
    max_seconds : float, optional
        Wall-time budget of the sampling in seconds (default None: none): the run stops after
        the first step past it, checkpointed, and is reported unconverged unless the chain
        meets the criteria. The chain up to the stop is the same as an unbudgeted run's, so a
        run stopped by the budget resumes to the same chain; only where it stops depends on
        the machine's speed.
    thin : int
        Keep every ``thin``-th step after burn-in (default 1).
    seed : int, optional
        Seeds emcee's random state and the initial positions. None draws fresh entropy (recorded
        in ``Results.settings["seed"]``).
    start : None, array or MAP result, optional
        None: each walker drawn from the prior (``prior_transform`` of uniform ``u``; walkers
        with ``log_prob = -inf`` are redrawn). An array of shape (ndim,), a dict name -> value
        or an object with ``theta`` (e.g. :func:`curling.optimize.find_map`'s result): a
        Gaussian ball around it. An array of shape (nwalkers, ndim): the initial positions.
    init_scale : float
        Ball radius as a fraction of each parameter's prior scale (half the prior's
        16-84 % range; default 1e-3).
    moves : str, emcee move or list of (move, weight), optional
        emcee's moves (default None: the stretch move). A name of :data:`MOVES`: ``"stretch"``
        (the stretch move, Goodman & Weare 2010), ``"de"`` (differential evolution with 20 %
        snooker moves, ter Braak & Vrugt 2008: ``[(DEMove(), 0.8), (DESnookerMove(), 0.2)]`` of
        :mod:`curling.samplers.moves`, vectorised over the walkers; the short setting's),
        ``"stretch-de"`` (``[(StretchMove(), 0.5), (DEMove(), 0.5)]``).
    reparam : None, "auto" or dict, optional
        The space the walkers move in (:class:`curling.parameters.Reparametrisation`): None
        (default) the parameters themselves; ``"auto"`` the transforms of
        :func:`curling.parameters.default_reparam` (``1 / r_cut`` for every free truncation
        radius whose prior's lower bound is > 0; the short setting's); a dict
        ``{name: "log" | "inverse" | "cartesian"}`` (``"log"`` and ``"inverse"`` need a prior
        with a positive lower bound; ``"cartesian"`` on ``<c>.e`` samples it with ``<c>.theta``
        as ``(e cos 2 theta, e sin 2 theta)``, the angle's prior spanning at most 180 deg). The
        sampled density carries the transform's Jacobian, so the posterior is unchanged; the
        chain, the samples and the checkpoint's chain are in the parameters, and the checkpoint
        records the transforms (a checkpoint of another space is refused).
    pool : object with ``map``, optional
        ``curling.parallel.pool(n, model)``, ``mpi_pool(model)`` (the model is sent once), or
        any pool (``multiprocessing.Pool``, schwimmbad, ``MPIPoolExecutor``).
    checkpoint : str or path, optional
        HDF5 checkpoint file, rewritten atomically every ``checkpoint_every`` steps, on
        interruption and at the end.
    checkpoint_every : int, optional
        Steps between checkpoints; None (default): every 100 steps, and at least 10 % of the
        chain apart (a write rewrites the whole chain; a kill loses at most a tenth of it).
    resume : bool
        Continue from ``checkpoint`` when it exists (default True); False starts afresh and
        overwrites it. A checkpoint of another model or other settings is refused.
    progress : bool, optional
        tqdm progress bar (elapsed time, steps per second, time left to ``nsteps``; with
        ``converge`` also tau and the chain's length in tau at the last check), refreshed at
        least every second; None (default) shows it when stderr is a terminal; False is quiet.
    callback : callable, optional
        ``callback(iteration, state)`` after each step (``iteration`` = steps done, ``state`` an
        ``emcee.State``). An exception raised there (e.g. ``KeyboardInterrupt``) stops the run;
        the completed steps are checkpointed first.
    """

    name = "emcee"

    #: the paper's setting (paper Sect. 4): ``EmceeSampler(**EmceeSampler.PAPER)``
    PAPER = {"nwalkers": 100, "nsteps": 10000, "burn": 3000}
    #: the documented short setting (the demo, ``curling fit``): 24 walkers with differential
    #: evolution moves until converged (50 tau, tau stable to 3 %), at most 200000 steps, the
    #: first 30 % discarded (docs/sampling.md, "Convergence": the measurements behind it)
    SHORT = {"nwalkers": 24, "nsteps": 200000, "burn": None, "converge": True, "moves": "de",
             "reparam": "auto"}
    #: the checkpoint's file name in a fit directory (an HDF5 file, see the module docstring)
    checkpoint_name = "checkpoint.h5"
    #: the walkers can start from given positions (``start=``)
    takes_start = True

    def __init__(self, *, nwalkers=None, nsteps=2000, burn=None, thin=1, seed=None, start=None,
                 init_scale=1e-3, moves=None, pool=None, checkpoint=None, checkpoint_every=None,
                 resume=True, progress=None, callback=None, converge=False, check_every=100,
                 tau_factor=50.0, tau_rtol=0.03, max_seconds=None, reparam=None):
        self.nwalkers = positive_int("nwalkers", nwalkers, _OWNER, 2, allow_none=True)
        self.nsteps = positive_int("nsteps", nsteps, _OWNER, 1)
        self.burn = positive_int("burn", burn, _OWNER, 0, allow_none=True)
        self._burn_given = self.burn
        if self.burn is None:
            self.burn = int(round(0.3 * self.nsteps))
        if self.burn >= self.nsteps:
            raise ValueError(f"{_OWNER}: burn must be < nsteps (the steps discarded at the "
                             f"start), got burn={self.burn}, nsteps={self.nsteps}")
        self.thin = positive_int("thin", thin, _OWNER, 1)
        self.seed = None if seed is None else resolve_seed(seed, _OWNER)
        self.start = start
        if isinstance(init_scale, bool) or not isinstance(init_scale, (int, float)) or \
                not (math.isfinite(init_scale) and init_scale > 0):
            raise ValueError(f"{_OWNER}: init_scale must be a finite float > 0 (fraction of "
                             f"the prior scale), got {init_scale!r}")
        self.init_scale = float(init_scale)
        if isinstance(moves, str) and moves not in MOVES:
            raise ValueError(f"{_OWNER}: moves must be one of {sorted(MOVES)}, an emcee move or a "
                             f"list of (move, weight), got {moves!r}")
        self.moves = moves
        if not (reparam is None or (isinstance(reparam, str) and reparam == "auto") or
                isinstance(reparam, dict)):
            raise TypeError(f"{_OWNER}: reparam must be None, 'auto' or a dict {{name: 'log' | "
                            f"'inverse' | 'cartesian'}}, got {reparam!r}")
        self.reparam = reparam
        self.pool = pool
        self.checkpoint = None if checkpoint is None else os.fspath(checkpoint)
        self.checkpoint_every = positive_int("checkpoint_every", checkpoint_every, _OWNER, 1,
                                             allow_none=True)
        # None: every 100 steps while the chain is short, then each time it grew by 10 % (a
        # write rewrites the whole chain, so a long chain's writes stay a small part of the run)
        self._ck_every, self._ck_growth = ((100, 0.1) if self.checkpoint_every is None else
                                           (self.checkpoint_every, 0.0))
        if not isinstance(resume, bool):
            raise TypeError(f"{_OWNER}: resume must be True or False, got {resume!r}")
        self.resume = resume
        if progress not in (None, True, False):
            raise TypeError(f"{_OWNER}: progress must be None, True or False, got {progress!r}")
        self.progress = progress
        if callback is not None and not callable(callback):
            raise TypeError(f"{_OWNER}: callback must be callable(iteration, state), got "
                            f"{callback!r}")
        self.callback = callback
        if not isinstance(converge, bool):
            raise TypeError(f"{_OWNER}: converge must be True or False, got {converge!r}")
        self.converge = converge
        self.check_every = positive_int("check_every", check_every, _OWNER, 2)
        for nm, v, lo in (("tau_factor", tau_factor, 1.0), ("tau_rtol", tau_rtol, 0.0)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or \
                    not (math.isfinite(v) and v > lo):
                raise ValueError(f"{_OWNER}: {nm} must be a finite number > {lo:g}, got {v!r}")
        self.tau_factor = float(tau_factor)
        self.tau_rtol = float(tau_rtol)
        if max_seconds is not None and (isinstance(max_seconds, bool) or
                                        not isinstance(max_seconds, (int, float)) or
                                        not (math.isfinite(max_seconds) and max_seconds > 0)):
            raise ValueError(f"{_OWNER}: max_seconds must be None or a finite number of seconds "
                             f"> 0 (a wall-time budget of the sampling), got {max_seconds!r}")
        self.max_seconds = None if max_seconds is None else float(max_seconds)
        self._start_array = None    # the validated start array (set by run)
        self._ncall_init = 0        # log_prob calls spent on the initial positions
        self._options = {"nwalkers": nwalkers, "nsteps": nsteps, "burn": self.burn,
                         "thin": thin, "seed": seed}

    @classmethod
    def paper(cls, **changes):
        """The paper's setting (100 walkers, 10000 steps, 3000 burn-in), with ``changes``."""
        return cls(**{**cls.PAPER, **changes})

    # -- the run ------------------------------------------------------------------------------
    def run(self, model):
        """Sample ``model``; returns :class:`curling.results.Results`.

        Raises
        ------
        ValueError
            Before sampling: nwalkers < 2 * ndim, bad or non-finite initial positions, initial
            positions outside the prior, a checkpoint of another model or other settings.
        """
        import emcee

        names, ndim = check_model(model)
        nwalkers = self.nwalkers if self.nwalkers is not None else max(32, 4 * ndim)
        if nwalkers < 2 * ndim:
            raise ValueError(f"{_OWNER}: nwalkers must be >= 2 * ndim = {2 * ndim} for the "
                             f"{ndim} parameters {list(names)}, got nwalkers={nwalkers}")
        start_desc = _start.start_description(self, names, ndim, nwalkers)
        fp = model_fingerprint(model)
        mapper, call, size, pool_desc = parallel.resolve(self.pool, model, fp, _OWNER)
        f = call("log_prob_blob")
        chk = None
        if self.checkpoint is not None:
            # temporaries of a checkpoint write interrupted by a kill (SIGKILL, power loss)
            remove_stale_temporaries(self.checkpoint)
        if self.checkpoint is not None and os.path.exists(self.checkpoint):
            if self.resume:
                chk = read_checkpoint(self.checkpoint)
            else:
                warnings.warn(f"{_OWNER}: resume=False: the checkpoint {self.checkpoint} is "
                              f"overwritten by a new run", stacklevel=user_stacklevel())
        seed = self.seed
        if chk is not None and seed is None:
            seed = chk["settings"]["seed"]
        if seed is None:
            seed = resolve_seed(None, _OWNER)
        reparam = self._reparam(model, names, ndim)
        chain_settings = {"nwalkers": nwalkers, "ndim": ndim, "param_names": list(names),
                          "seed": seed, "moves": moves_description(self.moves),
                          "start": start_desc}
        if reparam:
            chain_settings["reparam"] = dict(reparam.kinds)
        if chk is not None:
            check_resume(chk, fp, chain_settings, self.checkpoint)

        if not _vectorized(model, self.pool):
            def evaluate(x):
                out = list(mapper(f, list(x)))
                return ([float(o[0]) for o in out], [float(o[1]) for o in out])
        else:
            def evaluate(x):
                return model.log_prob_batch(x, log_likelihood=True)
        ens = Ensemble(make_moves(self.moves), evaluate, reparam, names)
        nsteps = self.nsteps
        store = Store(nsteps, nwalkers, ndim)
        ncall = 0
        if chk is None:
            p0, lp0, ll0 = _start.initial(self, model, names, ndim, nwalkers, seed, mapper, f)
            ncall += self._ncall_init
            accepted = np.zeros(nwalkers, dtype=np.int64)
            it0 = 0
            rs = np.random.RandomState(_mt_seed(seed)).get_state()
            last = (ens.to_sampler(p0), lp0, ll0)
        else:
            p0, lp0, ll0 = chk["initial"]
            it0 = min(chk["iteration"], nsteps)
            store.ensure(it0)
            store.chain[:it0], store.lps[:it0], store.lls[:it0] = (
                chk["chain"][:it0], chk["log_prob"][:it0], chk["log_likelihood"][:it0])
            accepted = chk["accepted"].copy()
            rs = chk["random_state"]
            # calls of all the earlier segments (checkpoints of older versions lack the count:
            # one call per walker and step then, plus the initial positions)
            ncall = chk["ncall"] if chk["ncall"] is not None else (it0 + 1) * nwalkers
            last = ((store.chain[it0 - 1], store.lps[it0 - 1], store.lls[it0 - 1]) if it0 > 0
                    else (p0, lp0, ll0))
            if it0 > 0 and chk.get("sampler_coords") is not None and \
                    chk["iteration"] == it0:
                last = (chk["sampler_coords"],) + last[1:]      # the walkers' own coordinates
            else:
                last = (ens.to_sampler(last[0]),) + last[1:]
            if chk["iteration"] > nsteps:
                warnings.warn(f"{_OWNER}: the checkpoint has {chk['iteration']} steps, more "
                              f"than nsteps={nsteps}; using its first {nsteps}", stacklevel=user_stacklevel())

        def save(it):
            if self.checkpoint is None:
                return
            _write_checkpoint(self.checkpoint, fp, chain_settings, it, store.chain[:it],
                              store.lps[:it], store.lls[:it], accepted, (p0, lp0, ll0),
                              state_rs[0], ncall, sampler_coords=state_rs[1])

        # the random state and the walkers' coordinates after the last completed step (copied
        # at each step only when a checkpoint needs them: a copy of the state costs ~20 us)
        state_rs = [rs, np.array(last[0])]
        t0 = time.perf_counter()
        it = it0
        written = it0 if chk is not None else -1
        show = self.progress
        if show is None:
            show = sys.stderr.isatty()
        checks = Checks(self)
        stopped_by = "nsteps"
        stop = checks.replay(store.chain, it0) if (self.converge and chk is not None) else False
        pbar = None
        if it0 < nsteps and not stop:
            from tqdm.auto import tqdm
            pbar = tqdm(total=nsteps, initial=it0, desc="emcee", unit="step",
                        disable=not show, leave=False, mininterval=1.0)
            state = ens.state(last[0], last[1], last[2], rs)
            prev = state.coords.copy()
            keep = self.checkpoint is not None
            try:
                if written < 0:
                    save(0)
                    written = 0
                for st in ens.sample(state, nsteps - it0):
                    if it >= store.size:
                        store.ensure(it + 1)
                    store.chain[it] = ens.to_params(st.coords)
                    store.lps[it] = st.blobs[:, 1]
                    store.lls[it] = st.blobs[:, 0]
                    accepted += np.any(st.coords != prev, axis=1)
                    prev[:] = st.coords
                    if keep:
                        state_rs[0], state_rs[1] = ens.random.get_state(), prev.copy()
                    it += 1
                    ncall += nwalkers
                    pbar.update(1)
                    if it < nsteps and due(it, written, self._ck_every, self._ck_growth):
                        save(it)
                        written = it
                    if self.callback is not None:
                        self.callback(it, emcee.State(store.chain[it - 1].copy(),
                                                      log_prob=store.lps[it - 1].copy(),
                                                      blobs=store.lls[it - 1].copy(),
                                                      random_state=state_rs[0]))
                    if self.converge and checks.due(it):
                        if checks.check(store.chain, it):
                            stopped_by = "converged"
                            break
                        pbar.set_postfix_str(checks.postfix(), refresh=False)
                    if self.max_seconds is not None and \
                            time.perf_counter() - t0 > self.max_seconds:
                        stopped_by = "max_seconds"
                        break
            except BaseException:
                if it > written:
                    save(it)
                raise
            finally:
                pbar.close()
            state_rs[0], state_rs[1] = ens.random.get_state(), prev.copy()
            save(it)
        elapsed = time.perf_counter() - t0

        n_done = it
        chain, lps, lls = store.chain[:n_done], store.lps[:n_done], store.lls[:n_done]
        burn = self._burn_at(n_done)
        post = chain[burn:]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=RuntimeWarning)
            diag = convergence_diagnostics(post, accepted, n_done, warn=False,
                                           max_rows=TAU_ROWS)
        prev_tau = checks.previous_tau(chain, n_done)
        diag.update(convergence_verdict(post, prev_tau, self.tau_factor, self.tau_rtol,
                                        max_rows=TAU_ROWS))
        diag["checks"] = checks.history
        diag["stopped_at"] = n_done
        diag["stopped_by"] = "converged" if stop else stopped_by
        if stopped_by == "max_seconds" and not diag["converged"]:
            diag["verdict"] += f"; stopped by the time budget max_seconds={self.max_seconds:g}"
        if not diag["converged"]:
            warnings.warn(f"{_OWNER}: {diag['verdict']}", ConvergenceWarning,
                          stacklevel=user_stacklevel())
        sl = slice(burn, None, self.thin)
        kept = chain[sl]
        settings = {**self._settings(), "burn": burn, "nwalkers": nwalkers, "seed": seed,
                    "moves": chain_settings["moves"],
                    "reparam": dict(reparam.kinds) if reparam else None,
                    "start": start_desc, "pool": pool_desc,
                    "pool_size": size, "resumed_from": it0 if chk is not None else None,
                    "elapsed_s": elapsed, "ncall": ncall, "emcee_version": emcee.__version__}
        return Results(param_names=names, samples=kept.reshape(-1, ndim),
                       log_prob=lps[sl].ravel(), log_likelihood=lls[sl].ravel(),
                       chain=kept, sampler=self.name, settings=settings, diagnostics=diag,
                       fingerprint=fp)

    def _settings(self):
        return {"nsteps": self.nsteps, "burn": self.burn, "thin": self.thin,
                "init_scale": self.init_scale, "checkpoint": self.checkpoint,
                "checkpoint_every": self.checkpoint_every, "converge": self.converge,
                "check_every": self.check_every, "tau_factor": self.tau_factor,
                "tau_rtol": self.tau_rtol, "max_seconds": self.max_seconds}

    def _reparam(self, model, names, ndim):
        """The :class:`~curling.parameters.Reparametrisation` of the ``reparam`` option (None
        when no parameter is transformed)."""
        if self.reparam is None:
            return None
        lower = np.asarray(model.prior_transform(np.zeros(ndim)), dtype=float)
        upper = np.asarray(model.prior_transform(np.ones(ndim)), dtype=float)
        if isinstance(self.reparam, str):
            # "auto": the default transforms where the prior's support allows them
            kinds = {n: k for n, k in default_reparam(names).items()
                     if _auto_allowed(n, k, dict(zip(names, lower)), dict(zip(names, upper)))}
        else:
            kinds = self.reparam
        if not kinds:
            return None
        try:
            return Reparametrisation(names, kinds, lower=lower, upper=upper)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{_OWNER}: reparam={self.reparam!r}: {exc}") from None

    def _burn_at(self, n):
        """Steps discarded of a chain of ``n`` steps."""
        if self._burn_given is not None:
            return min(self._burn_given, max(n - 1, 0))
        return int(round(0.3 * n)) if self.converge else min(self.burn, max(n - 1, 0))

    # -- initial positions ------------------------------------------------------------------------


def _vectorized(model, pool):
    """Whether the walkers are evaluated in one ``model.log_prob_batch`` call per sub-ensemble:
    the model evaluates a batch in one compiled call (``model.batched``) and no pool is used;
    else one call per walker. The numbers, hence the chain, are the same either way."""
    if pool is not None or not getattr(model, "batched", False):
        return False
    return callable(getattr(model, "log_prob_batch", None))


def _auto_allowed(name, kind, low, high):
    """Whether ``reparam="auto"`` applies the default transform ``kind`` to ``name``: a positive
    lower bound for 1 / x; a modulus >= 0 and an angle's prior of at most 180 deg for the
    Cartesian ellipticity."""
    if kind != "cartesian":
        return low[name] > 0
    t = f"{name.rpartition('.')[0]}.theta"
    return bool(low[name] >= 0 and np.isfinite(low[t]) and np.isfinite(high[t]) and
                high[t] - low[t] <= 180.0)


def _mt_seed(seed):
    """A 32-bit seed for emcee's RandomState from any non-negative int seed."""
    return int(np.random.SeedSequence(seed).generate_state(1)[0])
