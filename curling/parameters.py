"""Priors and the space of free parameters (paper §4).

A free parameter has a name (``"<component>.<param>"``, ``"cosmology.omega_m"``,
``"cosmology.w"`` or a likelihood's nuisance name) and a prior. :class:`ParameterSpace` keeps them
in order and maps a parameter vector ``theta`` (numpy array, in that order) to a dict and back.

The priors are cheap (plain ``math``, no ``scipy.stats`` per call): one ``logpdf`` of a scalar
costs well under a microsecond, and every method also takes arrays.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["Prior", "Uniform", "Normal", "LogUniform", "ParameterSpace", "paper_priors",
           "PAPER_COMPONENT", "Reparametrisation", "REPARAM_KINDS", "default_reparam"]

from ._validate import real as _real_checked  # noqa: E402

_LN_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_F64 = np.dtype(np.float64)


def _real(owner, name, value):
    return _real_checked(name, value, owner)


class Prior:
    """Base class of the one-dimensional priors.

    Subclasses implement ``logpdf`` (scalar fast path ``_logpdf1``), ``transform`` (the inverse
    CDF, mapping ``u`` in [0, 1] to the parameter, for nested sampling) and ``bounds`` (the
    support, ``(-inf, inf)`` when unbounded).
    """

    bounds = (-math.inf, math.inf)

    def _logpdf1(self, x):  # pragma: no cover - abstract
        raise NotImplementedError

    def logpdf(self, x):
        """Log prior density (in 1/[unit of the parameter]); ``-inf`` outside the support.

        Parameters
        ----------
        x : float or array

        Returns
        -------
        float or ndarray
        """
        if np.ndim(x) == 0:
            return self._logpdf1(float(x))
        xa = np.asarray(x, dtype=float)
        return np.vectorize(self._logpdf1, otypes=[float])(xa)

    def transform(self, u):  # pragma: no cover - abstract
        """The inverse CDF: ``u`` in [0, 1] (float or array) to the parameter's value."""
        raise NotImplementedError

    def contains(self, x):
        """True where ``x`` is inside the support."""
        lo, hi = self.bounds
        return (np.asarray(x) >= lo) & (np.asarray(x) <= hi)

    def sample(self, rng, size=None):
        """Random draws (``rng`` a ``numpy.random.Generator``)."""
        return self.transform(rng.random(size))


class Uniform(Prior):
    """Uniform prior on ``[low, high]``.

    Parameters
    ----------
    low, high : float, unit of the parameter, ``low < high``
    """

    def __init__(self, low, high):
        low = _real("Uniform", "low", low)
        high = _real("Uniform", "high", high)
        if not low < high:
            raise ValueError(f"Uniform: low must be < high, got low={low}, high={high}")
        self.low, self.high = low, high
        self.bounds = (low, high)
        self._lnw = -math.log(high - low)

    def _logpdf1(self, x):
        return self._lnw if self.low <= x <= self.high else -math.inf

    def logpdf(self, x):
        """Log-density at ``x`` (float or array; -inf outside the support)."""
        if np.ndim(x) == 0:
            x = float(x)
            return self._lnw if self.low <= x <= self.high else -math.inf
        x = np.asarray(x, dtype=float)
        return np.where((x >= self.low) & (x <= self.high), self._lnw, -np.inf)

    def transform(self, u):
        """``low + u (high - low)``."""
        return self.low + np.asarray(u, dtype=float) * (self.high - self.low) if np.ndim(u) \
            else self.low + float(u) * (self.high - self.low)

    def __repr__(self):
        return f"Uniform({self.low!r}, {self.high!r})"


class Normal(Prior):
    """Gaussian prior ``N(mu, sigma^2)`` (unbounded).

    Parameters
    ----------
    mu : float, unit of the parameter
    sigma : float, > 0, unit of the parameter
    """

    def __init__(self, mu, sigma):
        self.mu = _real("Normal", "mu", mu)
        self.sigma = _real("Normal", "sigma", sigma)
        if self.sigma <= 0:
            raise ValueError(f"Normal: sigma must be > 0, got {self.sigma}")
        self._c = -math.log(self.sigma) - _LN_SQRT_2PI

    def _logpdf1(self, x):
        z = (x - self.mu) / self.sigma
        return self._c - 0.5 * z * z

    def logpdf(self, x):
        """Log-density at ``x`` (float or array; -inf outside the support)."""
        if np.ndim(x) == 0:
            return self._logpdf1(float(x))
        z = (np.asarray(x, dtype=float) - self.mu) / self.sigma
        return self._c - 0.5 * z * z

    def transform(self, u):
        """``mu + sigma sqrt(2) erfinv(2u - 1)`` (the inverse CDF)."""
        from scipy.special import ndtri
        out = self.mu + self.sigma * ndtri(np.asarray(u, dtype=float))
        return float(out) if np.ndim(u) == 0 else out

    def __repr__(self):
        return f"Normal({self.mu!r}, {self.sigma!r})"


class LogUniform(Prior):
    """Log-uniform (Jeffreys) prior ``p(x) = 1/(x ln(high/low))`` on ``[low, high]``, ``0 < low < high``."""

    def __init__(self, low, high):
        low = _real("LogUniform", "low", low)
        high = _real("LogUniform", "high", high)
        if not 0 < low < high:
            raise ValueError(f"LogUniform: need 0 < low < high, got low={low}, high={high}")
        self.low, self.high = low, high
        self.bounds = (low, high)
        self._lnr = math.log(math.log(high / low))
        self._l0, self._l1 = math.log(low), math.log(high)

    def _logpdf1(self, x):
        return -math.log(x) - self._lnr if self.low <= x <= self.high else -math.inf

    def logpdf(self, x):
        """Log-density at ``x`` (float or array; -inf outside the support)."""
        if np.ndim(x) == 0:
            return self._logpdf1(float(x))
        x = np.asarray(x, dtype=float)
        ok = (x >= self.low) & (x <= self.high)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(ok, -np.log(np.where(ok, x, 1.0)) - self._lnr, -np.inf)

    def transform(self, u):
        """``low (high/low)^u``."""
        out = np.exp(self._l0 + np.asarray(u, dtype=float) * (self._l1 - self._l0))
        return float(out) if np.ndim(u) == 0 else out

    def __repr__(self):
        return f"LogUniform({self.low!r}, {self.high!r})"


class ParameterSpace:
    """Ordered named free parameters with their priors.

    Parameters
    ----------
    priors : mapping ``{name: Prior}``
        In the order of the parameter vector ``theta``.
    """

    def __init__(self, priors):
        if not isinstance(priors, Mapping):
            raise TypeError(f"priors must be a mapping {{name: Prior}}, got {type(priors).__name__}")
        for k, p in priors.items():
            if not isinstance(k, str) or not k:
                raise TypeError(f"parameter names must be non-empty strings, got {k!r}")
            if not isinstance(p, Prior):
                raise TypeError(f"the prior of {k!r} must be a curling.parameters.Prior "
                                f"(Uniform, Normal, LogUniform), got {p!r}")
        self.priors = dict(priors)
        self.names = tuple(self.priors)
        self._list = tuple(self.priors.values())
        self._index = {n: i for i, n in enumerate(self.names)}
        self._shape = (len(self.names),)
        self.bounds = np.array([p.bounds for p in self._list], dtype=float).reshape(-1, 2)

    @property
    def ndim(self):
        """Number of free parameters."""
        return len(self.names)

    def __len__(self):
        return len(self.names)

    def __repr__(self):
        return "ParameterSpace(" + ", ".join(f"{n}~{p!r}" for n, p in self.priors.items()) + ")"

    def index(self, name):
        """Position of ``name`` in theta."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no free parameter {name!r}; free: {list(self.names)}") from None

    def check_theta(self, theta):
        """theta as a 1-D float array of length ndim (TypeError/ValueError otherwise)."""
        if type(theta) is np.ndarray and theta.dtype == _F64 and theta.shape == self._shape:
            return theta
        try:
            t = np.asarray(theta, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"theta must be an array of {self.ndim} floats {list(self.names)}, "
                            f"got {theta!r}") from None
        if t.shape != (self.ndim,):
            raise ValueError(f"theta must have shape ({self.ndim},) for {list(self.names)}, "
                             f"got shape {t.shape}")
        return t

    def to_dict(self, theta):
        """``{name: float}`` from a parameter vector."""
        return dict(zip(self.names, map(float, theta)))

    def from_dict(self, values):
        """Parameter vector from ``{name: value}`` (every free name required, no extras)."""
        missing = [n for n in self.names if n not in values]
        extra = [k for k in values if k not in self._index]
        if missing or extra:
            raise ValueError(f"values must give exactly the free parameters {list(self.names)}; "
                             f"missing {missing}, unknown {extra}")
        return np.array([float(values[n]) for n in self.names])

    def log_prior(self, theta):
        """Sum of the log prior densities (``-inf`` outside the support)."""
        s = 0.0
        for p, x in zip(self._list, theta):
            v = p._logpdf1(x)
            if v == -math.inf:
                return -math.inf
            s += v
        return s

    def prior_table(self):
        """The priors as numbers for the compiled log prior (``curling.kernels.fastpath``).

        Returns
        -------
        (kinds, params) or None
            ``kinds`` (int64, ndim): 0 uniform, 1 normal, 2 log-uniform; ``params`` (float64,
            ndim x 3): ``(low, high, -ln(high - low))``, ``(mu, sigma, -ln sigma - ln sqrt(2
            pi))`` or ``(low, high, ln ln(high/low))``, the constants of :meth:`log_prior`
            (which the compiled sum reproduces bit for bit). None when a prior is of another
            class (including a subclass of these three), which only :meth:`log_prior` knows.
        """
        kinds = np.zeros(self.ndim, dtype=np.int64)
        pars = np.zeros((self.ndim, 3))
        for i, p in enumerate(self._list):
            if type(p) is Uniform:
                kinds[i], pars[i] = 0, (p.low, p.high, p._lnw)
            elif type(p) is Normal:
                kinds[i], pars[i] = 1, (p.mu, p.sigma, p._c)
            elif type(p) is LogUniform:
                kinds[i], pars[i] = 2, (p.low, p.high, p._lnr)
            else:
                return None
        return kinds, pars

    def outside(self, theta):
        """Names of the parameters of ``theta`` outside their prior support."""
        return [n for n, p, x in zip(self.names, self._list, theta) if p._logpdf1(float(x)) == -math.inf]

    def prior_transform(self, u):
        """Map the unit cube to theta (for nested sampling, e.g. dynesty)."""
        try:
            u = np.asarray(u, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"prior_transform: u must be an array of {self.ndim} floats in "
                            f"[0, 1], got {u!r}") from None
        if u.shape[-1:] != (self.ndim,):
            raise ValueError(f"u must have last dimension {self.ndim}, got shape {u.shape}")
        bad = ~((u >= 0.0) & (u <= 1.0))
        if bad.any():
            i = np.argwhere(bad)[0]
            raise ValueError(f"prior_transform: u must lie in the unit cube [0, 1], got "
                             f"u[{', '.join(map(str, i))}] = {u[tuple(i)]!r} (parameter "
                             f"{self.names[i[-1]]!r})")
        out = np.empty_like(u)
        for i, p in enumerate(self._list):
            out[..., i] = p.transform(u[..., i])
        return out

    def sample(self, rng, size=None):
        """Random draws from the prior, shape ``(size, ndim)`` (or ``(ndim,)``)."""
        shape = (self.ndim,) if size is None else (int(size), self.ndim)
        return self.prior_transform(rng.random(shape))


#: the component freed in the paper's runs (paper §4)
PAPER_COMPONENT = "halo1"


def paper_priors(cluster_truth, component=PAPER_COMPONENT):
    """The default uniform priors of the paper's runs (paper §4).

    ``x, y`` = truth +- 5"; ``e`` (Lenstool ellipticite) in [0, 0.95]; ``theta`` = truth +- 45 deg;
    ``r_core`` in [1, 300] kpc; ``r_cut`` in [200, 3000] kpc; ``sigma`` in [200, 1500] km/s;
    ``Omega_m`` in [0.05, 1]; ``w`` in [-2, -0.3].

    Parameters
    ----------
    cluster_truth : mapping
        ``cluster.truth`` (a dict with a ``"params"`` entry) or the parameter dict itself, with
        ``"<component>.x"``, ``".y"`` and ``".theta"`` of the freed component.
    component : str
        Name of the freed component (default ``"halo1"``).

    Returns
    -------
    dict ``{name: Prior}`` in the order x, y, e, theta, r_core, r_cut, sigma, omega_m, w.
    """
    p = cluster_truth.get("params", cluster_truth) if isinstance(cluster_truth, Mapping) else None
    if p is None:
        raise TypeError(f"cluster_truth must be a mapping (cluster.truth), got "
                        f"{type(cluster_truth).__name__}")
    c = component
    try:
        x0, y0, t0 = p[f"{c}.x"], p[f"{c}.y"], p[f"{c}.theta"]
    except KeyError:
        raise ValueError(f"cluster_truth has no {c}.x/{c}.y/{c}.theta; its parameters: "
                         f"{sorted(p)[:20]}") from None
    return {
        f"{c}.x": Uniform(x0 - 5.0, x0 + 5.0),
        f"{c}.y": Uniform(y0 - 5.0, y0 + 5.0),
        f"{c}.e": Uniform(0.0, 0.95),
        f"{c}.theta": Uniform(t0 - 45.0, t0 + 45.0),
        f"{c}.r_core": Uniform(1.0, 300.0),
        f"{c}.r_cut": Uniform(200.0, 3000.0),
        f"{c}.sigma": Uniform(200.0, 1500.0),
        "cosmology.omega_m": Uniform(0.05, 1.0),
        "cosmology.w": Uniform(-2.0, -0.3),
    }


# -- the sampler's space (curling/_reparam.py) -------------------------------------------------
from ._reparam import REPARAM_KINDS, Reparametrisation, default_reparam  # noqa: E402
