"""The initial positions of :class:`curling.samplers.emcee.EmceeSampler`: the prior, a ball
around a point (a MAP or search result) or given positions."""
from __future__ import annotations

import hashlib
import math

import numpy as np

_OWNER = "EmceeSampler"


def start_description(self, names, ndim, nwalkers):
    """The ``start`` option of the sampler ``self`` checked and described for the settings
    (sets ``self._start_array``)."""
    s = self.start
    if s is None or (isinstance(s, str) and s == "prior"):
        return "prior"
    if isinstance(s, dict):
        missing = [n for n in names if n not in s]
        if missing:
            raise ValueError(f"{_OWNER}: start lacks the parameters {missing}")
        s = [s[n] for n in names]
    elif hasattr(s, "theta"):
        s = s.theta
    try:
        arr = np.array(s, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{_OWNER}: start must be None, an array of shape ({ndim},) or "
                        f"({nwalkers}, {ndim}), a dict or a MAP result, got {s!r}") from None
    if arr.shape == (ndim,):
        bad = [n for n, v in zip(names, arr) if not np.isfinite(v)]
        if bad:
            raise ValueError(f"{_OWNER}: start has non-finite values for {bad}: "
                             f"{dict(zip(names, arr.tolist()))}")
        self._start_array = arr
        return {"ball": arr.tolist(), "init_scale": self.init_scale}
    if arr.shape == (nwalkers, ndim):
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        if bad.size:
            raise ValueError(f"{_OWNER}: start has non-finite initial positions for walkers "
                             f"{bad.tolist()[:10]} (e.g. {arr[bad[0]].tolist()}); all "
                             f"must be finite and inside the prior")
        self._start_array = arr
        return {"positions_sha256": hashlib.sha256(
            np.ascontiguousarray(arr, dtype="<f8").tobytes()).hexdigest()}
    raise ValueError(f"{_OWNER}: start must have shape ({ndim},) (a ball centre) or "
                     f"({nwalkers}, {ndim}) (one position per walker), got {arr.shape}")

def initial(self, model, names, ndim, nwalkers, seed, mapper, f):
    """The walkers' initial positions, log_prob and log_likelihood (sets
    ``self._ncall_init``)."""
    rng = np.random.default_rng([seed, 1])
    s = self.start
    explicit = None
    if s is None or isinstance(s, str):
        def draw(k):
            u = rng.random((k, ndim))
            return np.array([np.asarray(model.prior_transform(ui), dtype=float)
                             for ui in u]).reshape(k, ndim)
    else:
        arr = self._start_array
        if arr.ndim == 2:
            explicit = arr
        else:
            lo = np.asarray(model.prior_transform(np.full(ndim, 0.16)), dtype=float)
            hi = np.asarray(model.prior_transform(np.full(ndim, 0.84)), dtype=float)
            scale = 0.5 * np.abs(hi - lo)
            fallback = np.maximum(np.abs(arr), 1.0)
            scale = np.where(np.isfinite(scale) & (scale > 0), scale, fallback)
            lp_c = float(model.log_prob(arr))
            if not lp_c > -math.inf:
                raise ValueError(f"{_OWNER}: the ball centre start is outside the prior or "
                                 f"has log_prob = {lp_c}: {dict(zip(names, arr.tolist()))}")

            def draw(k):
                return arr + self.init_scale * scale * rng.standard_normal((k, ndim))
    if explicit is not None:
        p = explicit.copy()
        out = list(mapper(f, list(p)))
        lp = np.array([o[0] for o in out], dtype=float)
        ll = np.array([o[1] for o in out], dtype=float)
        self._ncall_init = nwalkers
        bad = np.flatnonzero(~np.isfinite(lp))
        if bad.size:
            raise ValueError(f"{_OWNER}: {bad.size} initial positions have log_prob = -inf "
                             f"(outside the prior or impossible), walkers "
                             f"{bad.tolist()[:10]}, e.g. "
                             f"{dict(zip(names, p[bad[0]].tolist()))}")
    else:
        p = np.empty((nwalkers, ndim))
        lp = np.full(nwalkers, -np.inf)
        ll = np.full(nwalkers, -np.inf)
        todo = np.arange(nwalkers)
        ncall = 0
        for _ in range(100):
            p[todo] = draw(todo.size)
            out = list(mapper(f, list(p[todo])))
            ncall += todo.size
            lp[todo] = [o[0] for o in out]
            ll[todo] = [o[1] for o in out]
            todo = np.flatnonzero(~np.isfinite(lp))
            if todo.size == 0:
                break
        else:
            raise ValueError(f"{_OWNER}: could not find finite log_prob for {todo.size} of "
                             f"{nwalkers} walkers in 100 draws "
                             f"({'prior' if _is_prior_start(s) else 'ball'})"
                             f"; give start= positions inside the posterior's support")
        self._ncall_init = ncall
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{_OWNER}: non-finite initial positions (check prior_transform)")
    from emcee.ensemble import walkers_independent
    if not walkers_independent(p):
        raise ValueError(f"{_OWNER}: the {nwalkers} initial positions are not linearly "
                         f"independent (a too small ball or identical walkers); increase "
                         f"init_scale (now {self.init_scale}) or spread start")
    return p, lp, ll


def _is_prior_start(s):
    return s is None or isinstance(s, str)
