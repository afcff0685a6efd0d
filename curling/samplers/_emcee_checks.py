"""The convergence checks and the chain store of :class:`curling.samplers.emcee.EmceeSampler`
(a ``converge`` run: tau of the chain after burn-in at multiples of ``check_every`` steps)."""
from __future__ import annotations

import numpy as np

from ..convergence import integrated_time

#: a convergence check is due when the chain grew by this fraction since the last one
CHECK_GROWTH = 0.05
#: the convergence checks estimate tau on the chain thinned to at most this many steps
TAU_ROWS = 4096


class Store:
    """The chain, log_prob and log_likelihood arrays of a run, grown by doubling up to the step
    limit (a large limit costs no memory until the chain is long)."""

    def __init__(self, nsteps, nwalkers, ndim):
        self.nsteps, self.nwalkers, self.ndim = nsteps, nwalkers, ndim
        self.size = 0
        self.chain = np.empty((0, nwalkers, ndim))
        self.lps = np.empty((0, nwalkers))
        self.lls = np.empty((0, nwalkers))
        self.ensure(min(nsteps, 1024))

    def ensure(self, n):
        if n <= self.size:
            return
        size = min(self.nsteps, max(n, 2 * self.size, 1024))
        for name in ("chain", "lps", "lls"):
            old = getattr(self, name)
            new = np.empty((size,) + old.shape[1:])
            new[:self.size] = old[:self.size]
            setattr(self, name, new)
        self.size = size


def due(it, last, every, growth):
    """Whether step ``it`` is a multiple of ``every`` at least ``every`` steps and a fraction
    ``growth`` of the chain after the ``last`` one (a schedule that depends on the step only)."""
    if it % every:
        return False
    if last is None or last <= 0:
        return True
    return it - last >= every and it >= last * (1.0 + growth)


class Checks:
    """The convergence checks of a ``converge`` run, at every ``check_every`` steps: a pure
    function of the chain, so a resumed run replays them to the same decisions."""

    def __init__(self, sampler):
        self.s = sampler
        self.history = []       # [{"step", "tau_max", "n_tau", "stable"}]
        self.prev = None
        self.last = None        # the step of the last check

    def _tau(self, chain, it):
        b = self.s._burn_at(it)
        return tau_of(chain[b:it])

    def due(self, it):
        """Whether a check is due at step ``it``: a multiple of ``check_every``, and the chain
        grew by at least CHECK_GROWTH since the last check (each check then costs a bounded
        fraction of the run)."""
        return due(it, self.last, self.s.check_every, CHECK_GROWTH)

    def check(self, chain, it):
        self.last = it
        tau = self._tau(chain, it)
        b = self.s._burn_at(it)
        n_tau = (it - b) / float(np.max(tau))
        stable = self.prev is not None and \
            float(np.max(np.abs(tau - self.prev) / tau)) < self.s.tau_rtol
        self.prev = tau
        self.history.append({"step": int(it), "tau_max": float(np.max(tau)),
                             "n_tau": float(n_tau), "stable": bool(stable)})
        return bool(stable and n_tau >= self.s.tau_factor)

    def replay(self, chain, it0):
        done = False
        for it in range(self.s.check_every, it0 + 1, self.s.check_every):
            if not self.due(it):
                continue
            done = self.check(chain, it)
            if done:
                break
        return done

    def previous_tau(self, chain, n):
        """tau at the check before ``n`` steps (None when there is none)."""
        done = [h["step"] for h in self.history if h["step"] < n]
        k = done[-1] if done else (n - 1) // self.s.check_every * self.s.check_every
        if k <= 0:
            k = n // 2
        if k < 4:
            return None
        return self._tau(chain, k)

    def postfix(self):
        if not self.history:
            return ""
        h = self.history[-1]
        return f"tau {h['tau_max']:.0f}, {h['n_tau']:.0f}/{self.s.tau_factor:g} tau"


def tau_of(chain):
    """tau (steps) of a chain for the convergence checks and the verdict: the chain thinned
    to at most TAU_ROWS steps (:func:`curling.convergence.integrated_time`)."""
    if chain.shape[0] < 2:
        return np.full(chain.shape[2], np.inf)
    return np.maximum(integrated_time(chain, max_rows=TAU_ROWS), 1.0)
