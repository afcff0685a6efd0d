"""The step loop of :class:`curling.samplers.emcee.EmceeSampler`: emcee's moves, driven without
``EnsembleSampler``'s per-step bookkeeping, in the sampler's space of a reparametrisation.

The loop draws the move of each step as ``EnsembleSampler.sample`` does (one uniform number
against the cumulative weights) and hands the moves emcee's model tuple, so with the same random
state it makes the same chain as emcee; what it drops is the copy of the random state at every
step and the per-walker conversions of ``EnsembleSampler.compute_log_prob``.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

_OWNER = "EmceeSampler"


def parse_moves(moves):
    """emcee's reading of a ``moves`` argument: (list of moves, normalised weights)."""
    from emcee.moves import StretchMove
    if moves is None:
        ms, w = [StretchMove()], [1.0]
    elif isinstance(moves, Iterable):
        try:
            ms, w = zip(*moves)
        except TypeError:
            ms, w = list(moves), np.ones(len(moves))
    else:
        ms, w = [moves], [1.0]
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if w.size != len(ms) or not np.all(np.isfinite(w) & (w >= 0)) or not w.sum() > 0:
        raise ValueError(f"{_OWNER}: the move weights must be finite, >= 0 and not all zero, "
                         f"got {w.tolist()}")
    return list(ms), w / np.sum(w)


class Ensemble:
    """The walkers' steps in the sampler's space ``y`` (parameters ``x = reparam.to_params(y)``).

    Parameters
    ----------
    moves : emcee move, list of moves or of (move, weight), or None (the stretch move)
        The moves, as ``emcee.EnsembleSampler`` takes them.
    evaluate : callable(x) -> (log_prob, log_likelihood)
        The model at the rows of ``x`` (n, ndim), parameter units; arrays of n floats.
    reparam : curling.parameters.Reparametrisation or None
        The sampler's space; None: the parameters themselves.
    names : sequence of str
        The parameter names (for the error messages).
    """

    def __init__(self, moves, evaluate, reparam, names):
        self.moves, self.weights = parse_moves(moves)
        cdf = np.cumsum(self.weights)
        self._cdf = cdf / cdf[-1]
        self.evaluate = evaluate
        self.reparam = reparam if reparam else None
        self.names = tuple(names)
        self.random = np.random.RandomState()

    def to_params(self, y):
        """The parameters of sampler coordinates ``y``."""
        return y if self.reparam is None else self.reparam.to_params(y)

    def to_sampler(self, x):
        """The sampler coordinates of parameters ``x``."""
        return np.array(x, dtype=float) if self.reparam is None else self.reparam.to_sampler(x)

    def log_jacobian(self, y):
        """``ln |dx/dy|`` of the rows of ``y`` (zeros without a reparametrisation)."""
        if self.reparam is None:
            return np.zeros(len(y))
        return self.reparam.log_jacobian(y)

    def compute(self, y):
        """emcee's ``compute_log_prob_fn``: the sampler-space log density of the rows of ``y`` and
        the blobs ``(log_likelihood, log_prob)`` (the model's, in the parameters)."""
        y = np.asarray(y, dtype=float)
        if not np.all(np.isfinite(y)):
            w = int(np.flatnonzero(~np.all(np.isfinite(y), axis=1))[0])
            raise ValueError(f"{_OWNER}: a move proposed a non-finite position "
                             f"{dict(zip(self.names, y[w].tolist()))} (sampler coordinates)")
        n = y.shape[0]
        lp = np.full(n, -np.inf)
        ll = np.full(n, -np.inf)
        if self.reparam is None:
            lp[:], ll[:] = self.evaluate(y)
            lj = 0.0
        else:
            lj = self.reparam.log_jacobian(y)
            inside = np.isfinite(lj)
            if inside.all():
                lp[:], ll[:] = self.evaluate(self.reparam.to_params(y))
            elif inside.any():
                lp[inside], ll[inside] = self.evaluate(self.reparam.to_params(y[inside]))
        if np.any(np.isnan(lp)):
            w = int(np.flatnonzero(np.isnan(lp))[0])
            raise ValueError(f"{_OWNER}: log_prob returned NaN at "
                             f"{dict(zip(self.names, self.to_params(y[w]).tolist()))}")
        return lp + lj, np.column_stack([ll, lp])

    def state(self, y, lp, ll, random_state):
        """An ``emcee.State`` at sampler coordinates ``y`` with the model's ``lp``, ``ll`` there."""
        import emcee
        y = np.array(y, dtype=float)
        lp = np.asarray(lp, dtype=float)
        return emcee.State(y, log_prob=lp + self.log_jacobian(y),
                           blobs=np.column_stack([np.asarray(ll, dtype=float), lp]),
                           random_state=random_state)

    def sample(self, state, iterations):
        """Yield the state after each of ``iterations`` steps (the same State object, updated in
        place by the moves, as emcee's ``sample``)."""
        from emcee.model import Model
        self.random.set_state(state.random_state)
        model = Model(None, self.compute, map, self.random)
        moves, cdf = self.moves, self._cdf
        for _ in range(iterations):
            # numpy's choice(moves, p=weights): one uniform number, even for a single move
            k = int(cdf.searchsorted(self.random.random_sample(), side="right"))
            state, _ = moves[k].propose(model, state)
            yield state


#: the named move mixes of the ``moves`` option (the moves of :mod:`curling.samplers.moves`:
#: differential evolution vectorised over the walkers)
MOVES = {"stretch": "emcee's stretch move (a = 2)",
         "de": "0.8 DEMove + 0.2 DESnookerMove (differential evolution, ter Braak & Vrugt 2008; "
               "curling.samplers.moves)",
         "stretch-de": "0.5 StretchMove + 0.5 DEMove (curling.samplers.moves)"}


def make_moves(moves):
    """emcee's moves of a ``moves`` option (a name of MOVES: new move objects per run)."""
    if not isinstance(moves, str):
        return moves
    from emcee.moves import StretchMove

    from . import moves as cm
    return {"stretch": lambda: None,
            "de": lambda: [(cm.DEMove(), 0.8), (cm.DESnookerMove(), 0.2)],
            "stretch-de": lambda: [(StretchMove(), 0.5), (cm.DEMove(), 0.5)]}[moves]()


def moves_description(moves):
    if isinstance(moves, str):
        # the mix's content, so that a checkpoint of another mix of the same name is refused
        return moves if moves == "stretch" else f"{moves}: {MOVES[moves]}"
    if moves is None:
        return "StretchMove(a=2.0)"
    if isinstance(moves, (int, float)):
        return float(moves)             # the weight of a (move, weight) pair
    if isinstance(moves, (list, tuple)):
        return [moves_description(m) for m in moves]
    d = {k: v for k, v in sorted(vars(moves).items()) if isinstance(v, (int, float, str, bool))}
    return f"{type(moves).__module__}.{type(moves).__name__}({d})"
