"""Convergence of MCMC chains: the integrated autocorrelation time, the effective sample size
and the verdict (converged or not, and why) that :class:`curling.results.Results` records.

The criterion (docs/sampling.md): the chain after burn-in is at least 50 times the longest
integrated autocorrelation time tau (Sokal's windowed estimator as in emcee, Foreman-Mackey et
al. 2013; :func:`integrated_time`), tau changed by less than a few per cent between two checks,
and no walker is stuck (acceptance near zero while the others move).
"""
from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from ._stack import user_stacklevel

__all__ = ["ConvergenceWarning", "convergence_diagnostics", "convergence_verdict",
           "integrated_time"]


class ConvergenceWarning(UserWarning):
    """The chain is unconverged: too short for a reliable autocorrelation time (fewer than 50
    tau), tau still changing, or stuck walkers."""


def integrated_time(chain: Any, c: float = 5.0, max_rows: int | None = None) -> np.ndarray:
    """The integrated autocorrelation time tau of each parameter of an ensemble chain (steps).

    The estimator of ``emcee.autocorr.integrated_time(chain, c=c, tol=0)`` (Sokal's adaptive
    window, the autocorrelation function averaged over the walkers; Goodman & Weare 2010,
    Foreman-Mackey et al. 2013), computed with one batched real FFT per block of columns
    instead of one FFT per walker and parameter.

    Parameters
    ----------
    chain : array (nsteps, nwalkers, ndim)
        The chain, in the parameters' units.
    c : float
        Sokal's window constant: the window is the smallest M with M >= c tau(M) (default 5).
    max_rows : int, optional
        When the chain is longer, every k-th step is used (k = ceil(nsteps / max_rows)) and
        the thinned chain's tau is multiplied by k: an estimate for the chain's convergence
        checks, whose cost then no longer grows with the chain (accurate to about k steps, so
        for tau much larger than k). None (default) uses every step.

    Returns
    -------
    ndarray (ndim,)
        tau in steps of the given chain; NaN for a parameter that never changes.
    """
    x = np.asarray(chain, dtype=float)
    if x.ndim != 3:
        raise ValueError(f"integrated_time: chain must be (nsteps, nwalkers, ndim), got shape "
                         f"{x.shape}")
    k = 1
    if max_rows is not None:
        if isinstance(max_rows, bool) or not isinstance(max_rows, (int, np.integer)) or \
                max_rows < 2:
            raise ValueError(f"integrated_time: max_rows must be an int >= 2 or None, got "
                             f"{max_rows!r}")
        k = max(1, -(-x.shape[0] // int(max_rows)))
        # the last steps kept, so that the thinned chain ends where the chain ends
        x = x[(x.shape[0] - 1) % k::k]
    n_t, n_w, n_d = x.shape
    nfft = 2 * (1 << max(int(n_t - 1).bit_length(), 0))
    f = np.zeros((n_t, n_d))
    cols = max(1, int(2 ** 22 // max(nfft, 1)))      # ~64 MB of complex spectrum per block
    flat = x.reshape(n_t, n_w * n_d)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j0 in range(0, n_w * n_d, cols):
            y = flat[:, j0:j0 + cols]
            y = y - y.mean(axis=0)
            spec = np.fft.rfft(y, n=nfft, axis=0)
            acf = np.fft.irfft(spec.real ** 2 + spec.imag ** 2, n=nfft, axis=0)[:n_t]
            acf /= acf[0]
            idx = np.arange(j0, j0 + y.shape[1]) % n_d
            np.add.at(f.T, idx, acf.T)
    f /= n_w
    taus = 2.0 * np.cumsum(f, axis=0) - 1.0
    out = np.empty(n_d)
    for d in range(n_d):
        m = np.arange(n_t) < c * taus[:, d]
        w = int(np.argmin(m)) if np.any(m) else n_t - 1
        out[d] = taus[w, d]
    return out * k


def convergence_diagnostics(chain: np.ndarray, accepted: Any, nsteps_total: int,
                            warn: bool = True, max_rows: int | None = None) -> dict[str, Any]:
    """The emcee diagnostics of a post-burn chain of shape (nsteps, nwalkers, ndim).

    ``tau`` from :func:`integrated_time` (emcee's estimator, in steps; on the chain thinned to
    ``max_rows`` steps when given), ``ess = nsteps * nwalkers / tau``, ``n_tau = nsteps /
    max(tau)``; a :class:`ConvergenceWarning` when the chain is shorter than 50 tau.
    """
    nsteps, nwalkers, ndim = chain.shape
    out = {"acceptance_fraction": (np.asarray(accepted, float) / max(nsteps_total, 1)).tolist()}
    if nsteps < 2:
        out.update(tau=[math.nan] * ndim, ess=[float(nwalkers * nsteps)] * ndim, n_tau=0.0)
        return out
    with np.errstate(invalid="ignore"):
        tau = np.maximum(integrated_time(chain, max_rows=max_rows), 1.0)
    n_tau = nsteps / float(np.max(tau))
    if warn and n_tau < 50:
        warnings.warn(f"the chain after burn-in is {nsteps} steps, only {n_tau:.1f} times the "
                      f"longest integrated autocorrelation time (tau = "
                      f"{np.round(tau, 1).tolist()} steps); at least 50 tau are recommended: "
                      f"run longer (nsteps)", ConvergenceWarning, stacklevel=user_stacklevel())
    out.update(tau=tau.tolist(), ess=(nsteps * nwalkers / tau).tolist(), n_tau=n_tau)
    return out


def convergence_verdict(chain: np.ndarray, previous_tau: Any = None, tau_factor: float = 50.0,
                        tau_rtol: float = 0.03, stuck_fraction: float = 0.2,
                        max_rows: int | None = None) -> dict[str, Any]:
    """The convergence verdict of a post-burn MCMC chain of shape (nsteps, nwalkers, ndim).

    Converged when (1) the chain is at least ``tau_factor`` times the longest integrated
    autocorrelation time tau (``emcee.autocorr.integrated_time``, Sokal's windowed estimator;
    Goodman & Weare 2010, Foreman-Mackey et al. 2013), (2) every parameter's tau changed by less
    than ``tau_rtol`` (relative) since ``previous_tau`` (the estimate on a shorter part of the
    same chain) and (3) no walker is stuck: a walker whose acceptance fraction over the chain is
    below ``stuck_fraction`` times the median walker's (or zero) samples nothing.

    Parameters
    ----------
    chain : ndarray (nsteps, nwalkers, ndim)
        The chain after burn-in, in the parameters' units.
    previous_tau : array (ndim,), optional
        tau (steps) at the previous check; None fails criterion (2).
    tau_factor : float
        Required chain length in units of tau (default 50).
    tau_rtol : float
        Largest relative change of tau allowed (default 0.03).
    stuck_fraction : float
        A walker is stuck below this fraction of the median acceptance (default 0.2).
    max_rows : int, optional
        tau on the chain thinned to at most this many steps (:func:`integrated_time`; the
        estimator of emcee's convergence checks); None uses every step.

    Returns
    -------
    dict
        ``converged`` (bool), ``verdict`` (a sentence), ``tau`` (steps, per parameter),
        ``n_tau`` (chain length / max tau),
        ``tau_change`` (largest relative change, NaN without ``previous_tau``),
        ``stuck_walkers`` (indices), ``walker_acceptance`` (per walker, over ``chain``).
    """
    chain = np.asarray(chain, dtype=float)
    if chain.ndim != 3:
        raise ValueError(f"convergence_verdict: chain must be (nsteps, nwalkers, ndim), got "
                         f"shape {chain.shape}")
    nsteps, nwalkers, ndim = chain.shape
    if nsteps >= 2:
        moved = np.any(chain[1:] != chain[:-1], axis=2)
        acc = moved.mean(axis=0)
    else:
        acc = np.zeros(nwalkers)
    med = float(np.median(acc))
    stuck = np.flatnonzero((acc <= 0) | (acc < stuck_fraction * med)).tolist()
    if nsteps < 2:
        tau = np.full(ndim, np.inf)
    else:
        with warnings.catch_warnings(), np.errstate(invalid="ignore"):
            warnings.simplefilter("ignore")
            tau = np.maximum(integrated_time(chain, max_rows=max_rows), 1.0)
    tau = np.where(np.isfinite(tau), tau, np.inf)        # a constant parameter: no estimate
    n_tau = nsteps / float(np.max(tau))
    if previous_tau is None:
        change = math.nan
    else:
        prev = np.asarray(previous_tau, dtype=float)
        with np.errstate(invalid="ignore"):
            change = float(np.max(np.abs(tau - prev) / tau))
        change = change if math.isfinite(change) else math.nan
    long_enough = n_tau >= tau_factor
    stable = math.isfinite(change) and change < tau_rtol
    ok = bool(long_enough and stable and not stuck)
    why = []
    if not long_enough:
        why.append(f"the chain after burn-in is {n_tau:.1f} tau long (< {tau_factor:g}; tau = "
                   f"{float(np.max(tau)):.3g} steps)")
    if not stable:
        why.append("tau is not yet stable" + ("" if not math.isfinite(change) else
                                              f" (changed by {100 * change:.1f} % > "
                                              f"{100 * tau_rtol:g} % since the previous check)"))
    if stuck:
        why.append(f"{len(stuck)} stuck walker(s) {stuck[:10]} (acceptance < "
                   f"{stuck_fraction:g} x the median {med:.2f})")
    verdict = ("converged: " + f"{n_tau:.0f} tau after burn-in, tau stable to "
               f"{100 * change:.1f} %, no stuck walker") if ok else \
        "unconverged: " + "; ".join(why)
    return {"converged": ok, "verdict": verdict, "tau": tau.tolist(), "n_tau": n_tau,
            "tau_change": change,
            "stuck_walkers": stuck, "walker_acceptance": acc.tolist()}
