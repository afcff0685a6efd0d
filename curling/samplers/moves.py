"""Vectorised differential-evolution moves for emcee.

emcee's red-blue moves accept or reject the proposals of a half-ensemble walker by walker in
Python, and its snooker move also builds each proposal in a Python loop: with a compiled batched
``log_prob`` (about 2 us per walker on the source plane) that bookkeeping dominates a step. The
moves here do the same work with NumPy over all the walkers of a sub-ensemble at once; they plug
into ``emcee.EnsembleSampler(moves=...)`` and draw from the sampler's random state, so a run is
reproducible and resumes exactly from a checkpoint of that state.

- :class:`DEMove`: differential evolution (ter Braak 2006; Nelson et al. 2014), the proposal of
  emcee's ``DEMove`` with the same random draws in the same order: with the same random state it
  gives the same chain, bit for bit.
- :class:`DESnookerMove`: the snooker update of ter Braak & Vrugt (2008), with a unit vector
  along the line through the anchor walker and the acceptance factor ``(ndim - 1) ln(|q - z| /
  |x - z|)`` of their Eq. (4) (emcee <= 3.1.6 scaled the jump by ``|x - z|`` and halved that
  factor, a proposal that does not satisfy detailed balance).

References: C. J. F. ter Braak (2006), Statistics and Computing 16, 239; C. J. F. ter Braak &
J. A. Vrugt (2008), Statistics and Computing 18, 435; B. Nelson, E. B. Ford & M. J. Payne
(2014), ApJS 210, 11.
"""
from __future__ import annotations

import math

import numpy as np
from emcee.moves import RedBlueMove
from emcee.state import State

__all__ = ["DEMove", "DESnookerMove"]


def _positive(owner, name, value, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    return float(value)


class _VectorRedBlue(RedBlueMove):
    """A red-blue move whose Metropolis decisions are taken for a sub-ensemble at once.

    The uniform numbers are drawn as one array of the sub-ensemble's size, which is the same
    stream as emcee's one draw per walker, in walker order."""

    def propose(self, model, state):
        """Update each sub-ensemble in turn against the others (emcee's ``Move`` protocol).

        Parameters
        ----------
        model : emcee's model tuple
            Holds ``compute_log_prob_fn`` and ``random`` (a ``numpy.random.RandomState``).
        state : emcee.State
            The ensemble (coordinates in parameter units, log-probabilities, blobs).

        Returns
        -------
        state : emcee.State
            The updated ensemble.
        accepted : ndarray of bool, shape (nwalkers,)
            Whether each walker's proposal was accepted.
        """
        nwalkers, ndim = state.coords.shape
        if nwalkers < 2 * ndim and not self.live_dangerously:
            raise RuntimeError(f"{type(self).__name__}: {nwalkers} walkers are fewer than twice "
                               f"the {ndim} dimensions; the ensemble would stay in a subspace")
        self.setup(state.coords)
        accepted = np.zeros(nwalkers, dtype=bool)
        inds = np.arange(nwalkers) % self.nsplits
        if self.randomize_split:
            model.random.shuffle(inds)
        for split in range(self.nsplits):
            s1 = inds == split
            sets = [state.coords[inds == j] for j in range(self.nsplits)]
            s = sets[split]
            c = sets[:split] + sets[split + 1:]
            q, factors = self.get_proposal(s, c, model.random)
            new_lp, new_blobs = model.compute_log_prob_fn(q)
            lnpdiff = factors + new_lp - state.log_prob[s1]
            with np.errstate(divide="ignore"):
                accepted[s1] = lnpdiff > np.log(model.random.rand(s.shape[0]))
            state = self.update(state, State(q, log_prob=new_lp, blobs=new_blobs), accepted, s1)
        return state, accepted


class DEMove(_VectorRedBlue):
    r"""Differential evolution, vectorised: ``q = x + gamma (x_a - x_b)``.

    ``x_a``, ``x_b`` are an ordered pair of distinct walkers of the complementary half-ensemble,
    drawn uniformly for each walker; ``gamma = gamma0 (1 + sigma n)`` with ``n`` standard normal
    (ter Braak 2006; Nelson et al. 2014). The proposal is symmetric. The same proposal and random
    draws as ``emcee.moves.DEMove``, without its Python loop over the walkers.

    Parameters
    ----------
    sigma : float
        Relative jitter of the scale factor (dimensionless; default 1e-5, emcee's).
    gamma0 : float, optional
        Mean scale factor (dimensionless); None (default): :math:`2.38 / \sqrt{2\,n_{dim}}`, the
        optimal scale for a Gaussian target (ter Braak 2006). A smaller value makes short
        jumps, accepted more often in a thin, curved ridge.
    nsplits : int
        Number of sub-ensembles updated in turn (default 2).
    """

    def __init__(self, sigma=1.0e-5, gamma0=None, nsplits=2):
        self.sigma = _positive("DEMove", "sigma", sigma)
        self.gamma0 = _positive("DEMove", "gamma0", gamma0, allow_none=True)
        super().__init__(nsplits=nsplits)

    def setup(self, coords):
        """Set the scale factor for ``coords`` of shape (nwalkers, ndim) (parameter units)."""
        self.g0 = self.gamma0 if self.gamma0 is not None else 2.38 / np.sqrt(2 * coords.shape[1])

    def get_proposal(self, s, c, random):
        """Proposals for the walkers ``s`` (ns, ndim) from the complementary sets ``c``.

        Parameters
        ----------
        s : ndarray, shape (ns, ndim)
            The walkers to move (parameter units).
        c : list of ndarray
            The complementary sub-ensembles (parameter units).
        random : numpy.random.RandomState
            The sampler's random state.

        Returns
        -------
        q : ndarray, shape (ns, ndim)
            The proposed positions (parameter units).
        factors : ndarray, shape (ns,)
            The log proposal ratios (zero: a symmetric proposal).
        """
        c = np.concatenate(c, axis=0)
        ns = s.shape[0]
        nc = c.shape[0]
        pairs = _pairs(nc)
        k = random.choice(pairs.shape[0], size=ns, replace=True)
        a, b = pairs[k, 0], pairs[k, 1]
        gamma = self.g0 * (1.0 + self.sigma * random.randn(ns, 1))
        return s + gamma * (c[b] - c[a]), np.zeros(ns)


_PAIRS = {}


def _pairs(n):
    """The n (n - 1) ordered pairs of distinct indices below ``n``, in emcee's order (the lower
    triangle, then its transpose)."""
    p = _PAIRS.get(n)
    if p is None:
        rows, cols = np.tril_indices(n, -1)
        p = np.column_stack([np.concatenate([rows, cols]), np.concatenate([cols, rows])])
        _PAIRS[n] = p
    return p


class DESnookerMove(_VectorRedBlue):
    r"""The snooker update of ter Braak & Vrugt (2008), vectorised.

    For a walker ``x`` three other walkers are drawn, one from each of the three other
    sub-ensembles (four in all), in random roles ``z``, ``z1``, ``z2``; with the unit vector
    ``e = (x - z) / |x - z|`` the proposal is ``q = x + gammas e . (z1 - z2) e``, a jump along
    the line through ``x`` and ``z``, accepted with the factor ``(|q - z| / |x - z|)^(ndim - 1)``
    (their Eq. 4). The moves along lines through other walkers follow curved posteriors better
    than parallel differential-evolution jumps.

    Parameters
    ----------
    gammas : float
        Scale of the jump (dimensionless; default 1.7, ter Braak & Vrugt's).
    """

    def __init__(self, gammas=1.7):
        self.gammas = _positive("DESnookerMove", "gammas", gammas)
        super().__init__(nsplits=4)

    def get_proposal(self, s, c, random):
        """Proposals for the walkers ``s`` (ns, ndim) from the three complementary sets ``c``.

        Parameters
        ----------
        s : ndarray, shape (ns, ndim)
            The walkers to move (parameter units).
        c : list of three ndarray
            The complementary sub-ensembles (parameter units).
        random : numpy.random.RandomState
            The sampler's random state.

        Returns
        -------
        q : ndarray, shape (ns, ndim)
            The proposed positions (parameter units).
        factors : ndarray, shape (ns,)
            The log proposal ratios ``(ndim - 1) ln(|q - z| / |x - z|)``.
        """
        ns, ndim = s.shape
        w = np.stack([cj[random.randint(len(cj), size=ns)] for cj in c], axis=1)   # (ns, 3, d)
        roles = np.argsort(random.rand(ns, 3), axis=1)           # a uniform permutation per walker
        w = np.take_along_axis(w, roles[:, :, None], axis=1)
        z, z1, z2 = w[:, 0], w[:, 1], w[:, 2]
        delta = s - z
        norm = np.sqrt(np.einsum("ij,ij->i", delta, delta))
        with np.errstate(invalid="ignore", divide="ignore"):
            e = delta / norm[:, None]
        step = self.gammas * np.einsum("ij,ij->i", e, z1 - z2)
        q = s + step[:, None] * e
        # |q - z| = |norm + step| on the line through z (a jump across z gives |norm + step|)
        with np.errstate(divide="ignore"):
            factors = (ndim - 1.0) * (np.log(np.abs(norm + step)) - np.log(norm))
        same = ~(norm > 0)                  # x = z: no line; propose staying put
        if np.any(same):
            q[same], factors[same] = s[same], 0.0
        return q, factors
