"""The paper's analyses of a fitted model (SPEC 7): mass profiles, magnification errors,
cosmology posteriors and the modellers' products.

Pure computations on a :class:`curling.Model` and its :class:`curling.Results`; they return plain
dicts, small records (:class:`PDF2D`) and astropy Tables, and write files only where asked
(:func:`hff_products`). The figures of these results are in :mod:`curling.figures`.

==============================  ==================================================================
paper figure                    functions
==============================  ==================================================================
Fig. 4 (mass profile)           :func:`mass_profile`
Figs. 5-7 (magnification)       :func:`magnification_map`, :func:`relative_error_map`,
                                :func:`area_vs_delta_mu`, :func:`conditional_median`,
                                :func:`magnification_bias`
Fig. 8 (cosmology)              :func:`cosmology_pdf`, :func:`stack_pdfs`, :func:`pdf_summary`
modellers' products             :func:`image_residuals`, :func:`uncertainty_maps`,
                                :func:`magnification_at`, :func:`hff_products`
==============================  ==================================================================

Speed: a mass model is a sum of components, so the deflection, the Hessian and the enclosed mass
are sums of the components' contributions at ``D_ls/D_s = 1``. The functions that loop over
posterior draws (:func:`mass_profile`, :func:`uncertainty_maps`) compute the part of the
components without free parameters (the cluster members, the other halos) once, and only the
freed components per draw; the sampled cosmology enters through ``D_ls/D_s`` alone (SPEC 1, 3).

See ``docs/analysis.md``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mass import MassModel
from .maps import Grid, enclosed_mass, hff_maps
from .model import COSMOLOGY_PARAMS, Model

__all__ = [
    "DEFAULT_GRID", "mass_profile", "magnification_map", "relative_error_map",
    "area_vs_delta_mu", "conditional_median", "magnification_bias", "PDF2D", "cosmology_pdf",
    "stack_pdfs", "pdf_summary", "image_residuals", "uncertainty_maps", "magnification_at",
    "hff_products", "HFF_FILES", "DEFAULT_OMEGA_M_EDGES", "DEFAULT_W_EDGES",
]

#: the paper's magnification field: 72" x 72" at 0.18" (400 x 400 pixels)
DEFAULT_GRID = Grid(72.0, 0.18)
#: default cosmology grid: the prior ranges of SPEC 7 in cells of 0.01 (omega_m) and 0.02 (w)
DEFAULT_OMEGA_M_EDGES = np.linspace(0.05, 1.0, 96)
DEFAULT_W_EDGES = np.linspace(-2.0, -0.3, 86)
#: the HFF deliverables written by :func:`hff_products`
HFF_FILES = ("kappa", "gamma", "alpha_x", "alpha_y")

_QUANTILES = {"median": 0.5, "p16": 0.16, "p84": 0.84, "p2.5": 0.025, "p97.5": 0.975}


# ------------------------------------------------------------------------------------------
# argument checks
# ------------------------------------------------------------------------------------------
def _check_results(results, owner):
    from .results import Results
    if not isinstance(results, Results):
        raise TypeError(f"{owner}: results must be a curling.Results, got "
                        f"{type(results).__name__}")


def _check_model_obj(model, owner):
    if not isinstance(model, Model):
        raise TypeError(f"{owner}: model must be a curling.Model, got {type(model).__name__}")


def _positive_int(name, value, owner):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or value < 1:
        raise ValueError(f"{owner}: {name} must be an integer >= 1, got {value!r}")
    return int(value)


def _z_source(z_s, mass, owner):
    try:
        z = float(z_s)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: z_s must be a redshift, got {z_s!r}") from None
    if not (math.isfinite(z) and z > mass.z_lens):
        raise ValueError(f"{owner}: z_s must be finite and > z_lens = {mass.z_lens}, got {z_s!r}")
    return z


def _grid(grid, owner):
    grid = DEFAULT_GRID if grid is None else grid
    if not isinstance(grid, Grid):
        raise TypeError(f"{owner}: grid must be a curling.maps.Grid, got {type(grid).__name__}")
    return grid


def _maps_pair(mu_best, mu_fid, owner):
    a = np.asarray(mu_best, dtype=float)
    b = np.asarray(mu_fid, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"{owner}: mu_best has shape {a.shape} but mu_fid has {b.shape}; "
                         "give maps on the same grid")
    if a.size == 0:
        raise ValueError(f"{owner}: mu_best and mu_fid are empty")
    return np.abs(a), np.abs(b)


def _theta_dict(model, theta, owner):
    """theta (array in the order of ``model.param_names``, or a mapping) as a dict."""
    if hasattr(theta, "keys"):
        vals = {str(k): float(v) for k, v in theta.items()}
        missing = [n for n in model.param_names if n not in vals]
        if missing:
            raise ValueError(f"{owner}: theta lacks the free parameters {missing}")
        return vals
    t = np.asarray(theta, dtype=float).ravel()
    if t.size != model.ndim:
        raise ValueError(f"{owner}: theta must have {model.ndim} values "
                         f"({list(model.param_names)}), got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{owner}: theta must be finite, got {t.tolist()}")
    return dict(zip(model.param_names, t.tolist()))


def _mass_and_cosmology(model, theta, cosmology, owner):
    """``(MassModel, Cosmology)`` from a Model at theta or a MassModel (theta None)."""
    if isinstance(model, Model):
        if theta is None:
            raise ValueError(f"{owner}: theta is required with a curling.Model (e.g. "
                             "results.best_theta)")
        if cosmology is not None:
            raise ValueError(f"{owner}: cosmology is set by theta for a curling.Model; give "
                             "cosmology= only with a MassModel")
        return model.mass_at(_theta_dict(model, theta, owner))
    if isinstance(model, MassModel):
        if theta is not None:
            raise ValueError(f"{owner}: theta is only for a curling.Model; a MassModel is "
                             "evaluated at its own parameters")
        return model, (model.cosmology if cosmology is None else cosmology)
    raise TypeError(f"{owner}: model must be a curling.Model or a curling.MassModel, got "
                    f"{type(model).__name__}")


class _Split:
    """A Model's mass as the fixed components (evaluated once) plus the freed ones."""

    def __init__(self, model, results, owner):
        _check_model_obj(model, owner)
        _check_results(results, owner)
        missing = [n for n in model.param_names if n not in results.param_names]
        if missing:
            raise ValueError(f"{owner}: results have no samples of the model's free parameters "
                             f"{missing} (results: {list(results.param_names)})")
        self.model = model
        self.results_names = results.param_names
        mass = model.mass
        comps = {n.partition(".")[0] for n in model.param_names}
        self.free = tuple(c for c in mass.names if c in comps)
        rest = [c for c in mass.names if c not in self.free]
        self.fixed = mass.select(rest) if rest else None

    def at(self, row):
        """(free-components MassModel or None, Cosmology) at one row of results.samples."""
        vals = dict(zip(self.results_names, map(float, row)))
        mass, cosmo = self.model.mass_at({n: vals[n] for n in self.model.param_names})
        return (mass.select(self.free) if self.free else None), cosmo


def _draws(results, n_draws, seed, owner):
    n = _positive_int("n_draws", n_draws, owner)
    return results.draw(n, seed=seed)


# ------------------------------------------------------------------------------------------
# Fig. 4: mass profiles
# ------------------------------------------------------------------------------------------
def _quantile_bands(values):
    q = np.quantile(values, list(_QUANTILES.values()), axis=0)
    return {k: q[i] for i, k in enumerate(_QUANTILES)}


def mass_profile(model, results, radii, center=(0.0, 0.0), n_draws=2000, seed=0, truth=None,
                 rtol=1e-6):
    """Circularly averaged enclosed mass ``M(<R)`` of posterior draws (paper Fig. 4).

    Each of ``n_draws`` random posterior samples (:meth:`curling.Results.draw`) gives the mass
    model :meth:`curling.Model.mass_at` and its profile :func:`curling.maps.enclosed_mass`. The
    components without free parameters are integrated once; only the freed ones (e.g.
    ``halo1``) per draw, so 2000 draws of one halo take seconds. ``M(<R)`` does not depend on
    the sampled cosmology (``kappa Sigma_crit`` is independent of ``D_ls/D_s``, and the kpc radii
    are converted with the fiducial cosmology, SPEC 1).

    Parameters
    ----------
    model : curling.Model
    results : curling.Results
        Its posterior (the columns are matched by name).
    radii : array_like, arcsec
        Circle radii (>= 0, finite), 1-D.
    center : (float, float), arcsec
        Centre of the circles in Lenstool's frame.
    n_draws : int
        Number of posterior realisations (the paper: 2000).
    seed : int or numpy Generator
        Seed of the draws.
    truth : curling.MassModel, optional
        The true mass model; its profile is returned as ``"truth"``.
    rtol : float
        Relative accuracy of each ``M(<R)`` (dimensionless).

    Returns
    -------
    dict
        ``radii`` (arcsec), ``radii_kpc`` (kpc, fiducial cosmology), ``median``, ``p16``,
        ``p84`` (68% band), ``p2.5``, ``p97.5`` (95% band), ``best`` (the minimum-chi2 sample),
        ``truth`` (or None) -- each an array of ``M(<R)`` in M_sun, shape ``(len(radii),)`` --,
        ``draws`` (M_sun, shape ``(n_draws, len(radii))``), ``center``, ``n_draws``,
        ``free_components``.
    """
    owner = "mass_profile"
    split = _Split(model, results, owner)
    try:
        r = np.asarray(radii, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: radii must be an array of numbers (arcsec), got "
                         f"{radii!r}") from None
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"{owner}: radii must be a non-empty 1-D array (arcsec), got shape "
                         f"{r.shape}")
    if not np.all(np.isfinite(r) & (r >= 0)):
        raise ValueError(f"{owner}: radii must be finite and >= 0 arcsec, got {r.tolist()}")
    if truth is not None and not isinstance(truth, MassModel):
        raise TypeError(f"{owner}: truth must be a curling.MassModel or None, got "
                        f"{type(truth).__name__}")
    draws = _draws(results, n_draws, seed, owner)

    def profile(m):
        return np.zeros(r.size) if m is None else np.asarray(
            enclosed_mass(m, r, center=center, rtol=rtol), dtype=float).reshape(r.size)

    fixed = profile(split.fixed)
    out = np.empty((draws.shape[0], r.size))
    for i, row in enumerate(draws):
        out[i] = fixed + profile(split.at(row)[0])
    best = fixed + profile(split.at(results.best_theta)[0])
    res = {"radii": r, "radii_kpc": r / model.mass.arcsec_per_kpc}
    res.update(_quantile_bands(out))
    res.update(best=best, truth=None if truth is None else profile(truth), draws=out,
               center=tuple(map(float, center)), n_draws=int(draws.shape[0]),
               free_components=split.free)
    return res


# ------------------------------------------------------------------------------------------
# Figs. 5-7: magnification
# ------------------------------------------------------------------------------------------
def magnification_map(model, theta=None, grid=None, z_s=10.0, cosmology=None, signed=False):
    """Magnification map of a model at ``z_s`` with the model's own cosmology.

    Parameters
    ----------
    model : curling.Model or curling.MassModel
        A Model is evaluated at ``theta`` with the cosmology of ``theta`` (its sampled
        ``omega_m``, ``w``; :meth:`curling.Model.mass_at`); a MassModel (e.g. the truth
        ``cluster.mass``, the fiducial model) at its own parameters in ``cosmology`` (default:
        its fiducial one).
    theta : array or mapping, optional
        Parameters of a Model, in the order of ``model.param_names`` (e.g.
        ``results.best_theta``); must be None for a MassModel.
    grid : curling.maps.Grid, optional
        Default :data:`DEFAULT_GRID` (72" at 0.18").
    z_s : float
        Source redshift (default 10, the paper's).
    cosmology : curling.Cosmology, optional
        Only with a MassModel.
    signed : bool
        Return the signed ``mu`` instead of ``|mu|`` (the paper's maps use ``|mu|``).

    Returns
    -------
    ndarray, shape ``grid.shape``
        ``|mu|`` (dimensionless; ``inf`` exactly on a critical curve).
    """
    owner = "magnification_map"
    grid = _grid(grid, owner)
    mass, cosmo = _mass_and_cosmology(model, theta, cosmology, owner)
    z = _z_source(z_s, mass, owner)
    mu = mass.magnification(grid.x, grid.y, z, cosmology=cosmo)
    return mu if signed else np.abs(mu)


def relative_error_map(mu_best, mu_fid):
    """``|mu_best - mu_fid| / |mu_fid|`` per pixel (paper Fig. 5).

    Parameters
    ----------
    mu_best, mu_fid : array_like, same shape
        Magnification maps (dimensionless) of the model and of the fiducial (true) lens; their
        absolute values are used, so signed maps give the same result as ``|mu|`` maps.

    Returns
    -------
    ndarray
        Dimensionless; NaN where both maps are infinite (a pixel centre on a critical curve of
        both), 0 where they agree.
    """
    a, b = _maps_pair(mu_best, mu_fid, "relative_error_map")
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(a - b) / b
    rel[np.isinf(a) & np.isinf(b)] = np.nan
    return rel


def area_vs_delta_mu(mu_best, mu_fid, grid=None, thresholds=None):
    """Total area where ``delta mu = | |mu_best| - |mu_fid| |`` exceeds a threshold (Fig. 6).

    Parameters
    ----------
    mu_best, mu_fid : array_like, shape ``grid.shape``
        Magnification maps (dimensionless; absolute values are used).
    grid : curling.maps.Grid, optional
        The maps' grid (gives the pixel area); default :data:`DEFAULT_GRID`.
    thresholds : array_like, optional
        Values of ``delta mu`` (dimensionless, finite, >= 0); default 61 values logarithmically
        spaced from 1e-3 to 1e3.

    Returns
    -------
    astropy.table.Table
        Columns ``delta_mu``, ``area`` (arcsec^2, the area with ``delta mu > delta_mu``,
        strictly), ``n_pixels``. Pixels where ``delta mu`` is NaN (both maps infinite) are never
        counted; an infinite ``delta mu`` exceeds every threshold.
    """
    owner = "area_vs_delta_mu"
    grid = _grid(grid, owner)
    a, b = _maps_pair(mu_best, mu_fid, owner)
    if a.shape != grid.shape:
        raise ValueError(f"{owner}: the maps have shape {a.shape}, the grid (ny, nx) = "
                         f"{grid.shape}")
    t = np.logspace(-3, 3, 61) if thresholds is None else np.asarray(thresholds, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t) & (t >= 0)):
        raise ValueError(f"{owner}: thresholds must be a non-empty 1-D array of finite values "
                         f">= 0, got {thresholds!r}")
    with np.errstate(invalid="ignore"):
        d = np.abs(a - b).ravel()
    d = np.sort(d[~np.isnan(d)])
    n = d.size - np.searchsorted(d, t, side="right")
    from astropy.table import Table
    tab = Table({"delta_mu": t, "area": n * grid.pixel_area, "n_pixels": n.astype(int)})
    tab["area"].unit = "arcsec2"
    tab.meta["pixel_area"] = grid.pixel_area
    return tab


def _log_index(b):
    """``10 log10 b`` (bins of 0.1 dex are unit intervals), NaN where ``b`` is not finite or
    not positive."""
    with np.errstate(divide="ignore", invalid="ignore"):
        u = 10.0 * np.log10(b)
    u[~np.isfinite(u)] = np.nan
    return u


def _bin_stats(a, b, u, u_center, width):
    """Statistics of ``a`` over the pixels in a logarithmic bin of the fiducial map.

    ``u = 10 log10 b`` per pixel of the fiducial ``b = |mu_fid|`` (NaN where not finite or
    zero; :func:`_log_index`); the bin is
    ``u_center - 5 width <= u < u_center + 5 width`` (``width`` in dex), so that adjacent bins
    of the default 0.1 dex share their edges exactly (``k + 0.5`` in floating point) and every
    pixel falls in one bin.
    """
    lo_u, hi_u = u_center - 5.0 * width, u_center + 5.0 * width
    lo, hi = 10.0 ** (lo_u / 10.0), 10.0 ** (hi_u / 10.0)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(a) & (u >= lo_u) & (u < hi_u)
    n = int(ok.sum())
    if n == 0:
        return lo, hi, 0, np.nan, np.nan, np.nan, np.nan
    sa = a[ok]
    p16, med, p84 = np.percentile(sa, [16.0, 50.0, 84.0])
    # the median of the fiducial values themselves (not of u, to avoid rounding)
    return lo, hi, n, float(np.median(b[ok])), float(med), float(p16), float(p84)


def _width(width, owner):
    w = float(width)
    if not (math.isfinite(w) and w > 0):
        raise ValueError(f"{owner}: width must be > 0 dex, got {width!r}")
    return w


def conditional_median(mu_best, mu_fid, k_min=0, k_max=32, width=0.1):
    """Median of ``|mu_best|`` in logarithmic bins of ``|mu_fid|`` (paper Fig. 7).

    Bin ``k`` is centred on ``10^(k/10)`` (so 1, 10, 100 and 1000 are bin centres) and is
    ``width`` dex wide: ``k - 5 width <= 10 log10|mu_fid| < k + 5 width``, i.e.
    ``10^(k/10 - width/2) <= |mu_fid| < 10^(k/10 + width/2)``. The comparison is made on
    ``10 log10|mu_fid|``, so that with the default 0.1 dex adjacent bins share their edge exactly
    and each pixel lies in one bin. The defaults (``k = 0 .. 32``) cover ``|mu_fid|`` from 1 to
    above 1000 without gaps. Only pixels where both maps are finite enter.

    Parameters
    ----------
    mu_best, mu_fid : array_like, same shape
        Magnification maps of the model and of the fiducial lens (dimensionless; absolute
        values are used).
    k_min, k_max : int
        First and last bin index (inclusive).
    width : float
        Bin width in dex (default 0.1).

    Returns
    -------
    astropy.table.Table
        One row per bin: ``k``, ``mu_center``, ``mu_lo``, ``mu_hi`` (bin limits in
        ``|mu_fid|``), ``n_pixels``, ``median_fid``, ``median_best``, ``p16_best``,
        ``p84_best`` and ``rel_bias = |median_best - median_fid| / median_fid``. Bins containing
        no pixel have ``n_pixels = 0`` and NaN statistics.
    """
    owner = "conditional_median"
    a, b = _maps_pair(mu_best, mu_fid, owner)
    for name, v in (("k_min", k_min), ("k_max", k_max)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"{owner}: {name} must be an integer, got {v!r}")
    if k_max < k_min:
        raise ValueError(f"{owner}: k_max must be >= k_min, got k_min={k_min}, k_max={k_max}")
    w = _width(width, owner)
    u = _log_index(b)
    rows = []
    for k in range(int(k_min), int(k_max) + 1):
        c = 10.0 ** (k / 10.0)
        lo, hi, n, mf, mb, p16, p84 = _bin_stats(a, b, u, float(k), w)
        rows.append((k, c, lo, hi, n, mf, mb, p16, p84, abs(mb - mf) / mf))
    from astropy.table import Table
    names = ("k", "mu_center", "mu_lo", "mu_hi", "n_pixels", "median_fid", "median_best",
             "p16_best", "p84_best", "rel_bias")
    tab = Table(rows=rows, names=names, dtype=(int, float, float, float, int) + (float,) * 5)
    tab.meta["width_dex"] = w
    return tab


def magnification_bias(mu_best, mu_fid, at=(10.0, 1000.0), width=0.1):
    """Relative magnification bias ``|median(mu_best) - median(mu_fid)| / median(mu_fid)``.

    The medians are over the pixels whose ``|mu_fid|`` lies in the ``width``-dex bin centred on
    each value of ``at`` (as in :func:`conditional_median`); the paper quotes ``at = 10`` and
    ``1000`` (SPEC 7).

    Parameters
    ----------
    mu_best, mu_fid : array_like, same shape
        Magnification maps (dimensionless; absolute values are used).
    at : float or sequence of float
        Bin centres in ``|mu_fid|`` (> 0).
    width : float
        Bin width in dex.

    Returns
    -------
    dict float -> float
        The bias (dimensionless) at each value of ``at``; NaN when its bin holds no pixel.
    """
    owner = "magnification_bias"
    a, b = _maps_pair(mu_best, mu_fid, owner)
    w = _width(width, owner)
    vals = np.atleast_1d(np.asarray(at, dtype=float))
    if vals.ndim != 1 or not np.all(np.isfinite(vals) & (vals > 0)):
        raise ValueError(f"{owner}: at must be magnifications > 0, got {at!r}")
    u = _log_index(b)
    out = {}
    for v in vals.tolist():
        _, _, n, mf, mb, _, _ = _bin_stats(a, b, u, 10.0 * math.log10(v), w)
        out[v] = abs(mb - mf) / mf if n else float("nan")
    return out


# ------------------------------------------------------------------------------------------
# Fig. 8: cosmology
# ------------------------------------------------------------------------------------------
def _edges(name, e, owner):
    arr = np.asarray(e, dtype=float)
    if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)) \
            or not np.all(np.diff(arr) > 0):
        raise ValueError(f"{owner}: {name} must be a 1-D array of >= 2 finite, increasing bin "
                         f"edges, got {e!r}")
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class PDF2D:
    """A normalised 2-D probability density on a rectangular grid of cells.

    Parameters
    ----------
    x_edges, y_edges : array_like
        Increasing cell edges of the first (``names[0]``, e.g. omega_m) and second parameter
        (e.g. w), in the parameters' units.
    density : array_like, shape ``(len(y_edges) - 1, len(x_edges) - 1)``
        Non-negative values per cell (row index = y, like the maps); normalised on
        construction so that ``sum(density * cell_area) = 1`` (density per unit x per unit y).
    names : (str, str)
        Parameter names.
    """

    x_edges: np.ndarray
    y_edges: np.ndarray
    density: np.ndarray
    names: tuple = COSMOLOGY_PARAMS

    def __post_init__(self):
        own = "PDF2D"
        xe = _edges("x_edges", self.x_edges, own)
        ye = _edges("y_edges", self.y_edges, own)
        d = np.array(self.density, dtype=float)
        if d.shape != (ye.size - 1, xe.size - 1):
            raise ValueError(f"{own}: density must have shape (len(y_edges) - 1, len(x_edges) - 1)"
                             f" = {(ye.size - 1, xe.size - 1)}, got {d.shape}")
        if not np.all(np.isfinite(d) & (d >= 0)):
            raise ValueError(f"{own}: density must be finite and >= 0")
        area = np.outer(np.diff(ye), np.diff(xe))
        total = float(np.sum(d * area))
        if not total > 0:
            raise ValueError(f"{own}: density is zero everywhere on the grid")
        d /= total
        d.flags.writeable = False
        names = tuple(str(n) for n in self.names)
        if len(names) != 2:
            raise ValueError(f"{own}: names must be two parameter names, got {self.names!r}")
        for k, v in (("x_edges", xe), ("y_edges", ye), ("density", d), ("names", names)):
            object.__setattr__(self, k, v)

    @property
    def x(self):
        """Cell centres along x (ndarray)."""
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def y(self):
        """Cell centres along y (ndarray)."""
        return 0.5 * (self.y_edges[1:] + self.y_edges[:-1])

    @property
    def cell_area(self):
        """Area of each cell, shape of ``density`` (units of x times units of y)."""
        return np.outer(np.diff(self.y_edges), np.diff(self.x_edges))

    def probabilities(self):
        """Probability of each cell (sums to 1), shape of ``density``."""
        return self.density * self.cell_area

    def marginal(self, axis):
        """Marginal density along ``axis`` (0 or "x": the first parameter; 1 or "y")."""
        if axis in (0, "x", self.names[0]):
            return self.probabilities().sum(axis=0) / np.diff(self.x_edges)
        if axis in (1, "y", self.names[1]):
            return self.probabilities().sum(axis=1) / np.diff(self.y_edges)
        raise ValueError(f"PDF2D.marginal: axis must be 0, 1, 'x', 'y' or a name in "
                         f"{self.names}, got {axis!r}")

    def same_grid(self, other):
        """True when ``other`` has the same cell edges (to 1e-12 relative)."""
        return (self.x_edges.shape == other.x_edges.shape
                and self.y_edges.shape == other.y_edges.shape
                and np.allclose(self.x_edges, other.x_edges, rtol=1e-12, atol=0)
                and np.allclose(self.y_edges, other.y_edges, rtol=1e-12, atol=0))


def _uniform(e):
    d = np.diff(e)
    return np.allclose(d, d[0], rtol=1e-9, atol=0)


def cosmology_pdf(results, bins=None, smooth=None, method="hist", names=COSMOLOGY_PARAMS):
    """The posterior density of ``(omega_m, w)`` on a grid (paper Fig. 8).

    Parameters
    ----------
    results : curling.Results
        A posterior with the two parameters ``names`` (its weights are used).
    bins : (array, array), optional
        Cell edges of omega_m and of w; default :data:`DEFAULT_OMEGA_M_EDGES` (0.05 to 1 by
        0.01) and :data:`DEFAULT_W_EDGES` (-2 to -0.3 by 0.02), the priors of SPEC 7. Use the
        same edges for every cluster to stack them with :func:`stack_pdfs`.
    smooth : float or (float, float), optional
        ``method="hist"``: standard deviation of a Gaussian smoothing kernel in the parameters'
        units (a pair: (omega_m, w); a number: both), applied with reflection at the grid edges
        (the prior bounds by default), which conserves the probability; needs uniformly spaced
        edges. ``method="kde"``: the ``bw_method`` of :class:`scipy.stats.gaussian_kde` (a
        number is the bandwidth factor; default Scott's rule).
    method : {"hist", "kde"}
        A weighted 2-D histogram (optionally smoothed) or a weighted Gaussian KDE evaluated at
        the cell centres (no boundary correction: near a prior bound it leaks probability
        outside the grid, which the normalisation then redistributes).
    names : (str, str)
        The two parameters (default ``("cosmology.omega_m", "cosmology.w")``).

    Returns
    -------
    PDF2D
        Normalised; samples outside the grid are dropped (``method="hist"``).
    """
    owner = "cosmology_pdf"
    _check_results(results, owner)
    names = tuple(names)
    if len(names) != 2:
        raise ValueError(f"{owner}: names must be two parameter names, got {names!r}")
    missing = [n for n in names if n not in results.param_names]
    if missing:
        raise ValueError(f"{owner}: results have no parameter(s) {missing}; they have "
                         f"{list(results.param_names)}")
    if bins is None:
        xe, ye = DEFAULT_OMEGA_M_EDGES, DEFAULT_W_EDGES
    else:
        try:
            xe, ye = bins
        except (TypeError, ValueError):
            raise ValueError(f"{owner}: bins must be a pair (omega_m edges, w edges), got "
                             f"{bins!r}") from None
    xe = _edges("bins[0]", xe, owner)
    ye = _edges("bins[1]", ye, owner)
    x, y = results[names[0]], results[names[1]]
    w = results.weights
    if method == "hist":
        h, _, _ = np.histogram2d(x, y, bins=[xe, ye], weights=w)
        dens = h.T / np.outer(np.diff(ye), np.diff(xe))
        if smooth is not None:
            s = np.broadcast_to(np.asarray(smooth, dtype=float), (2,))
            if not np.all(np.isfinite(s) & (s >= 0)):
                raise ValueError(f"{owner}: smooth must be >= 0 in the parameters' units, got "
                                 f"{smooth!r}")
            if not (_uniform(xe) and _uniform(ye)):
                raise ValueError(f"{owner}: smooth needs uniformly spaced bins")
            from scipy.ndimage import gaussian_filter
            sig = (s[1] / (ye[1] - ye[0]), s[0] / (xe[1] - xe[0]))
            dens = gaussian_filter(dens, sigma=sig, mode="reflect")
        if not np.sum(dens) > 0:
            raise ValueError(f"{owner}: no sample of {list(names)} falls inside the bins")
    elif method == "kde":
        from scipy.stats import gaussian_kde
        if smooth is not None and not isinstance(smooth, (int, float, np.floating, np.integer,
                                                          str)):
            raise ValueError(f"{owner}: with method='kde', smooth must be a bandwidth factor "
                             f"or 'scott'/'silverman', got {smooth!r}")
        kde = gaussian_kde(np.vstack([x, y]), bw_method=smooth, weights=w)
        cx = 0.5 * (xe[1:] + xe[:-1])
        cy = 0.5 * (ye[1:] + ye[:-1])
        gx, gy = np.meshgrid(cx, cy)
        dens = kde(np.vstack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    else:
        raise ValueError(f"{owner}: method must be 'hist' or 'kde', got {method!r}")
    return PDF2D(xe, ye, dens, names)


def stack_pdfs(pdfs):
    """The normalised product of independent posteriors on one grid (the stacked constraint).

    Parameters
    ----------
    pdfs : sequence of PDF2D (or a mapping label -> PDF2D)
        Per-cluster densities on identical grids (same ``names`` and edges).

    Returns
    -------
    PDF2D
        ``prod_i p_i`` normalised. The product is formed in logarithms, so that many sharp
        posteriors do not underflow.

    Raises
    ------
    ValueError
        For an empty input, different grids or names, or posteriors without overlap on the grid.
    """
    owner = "stack_pdfs"
    items = list(pdfs.values()) if hasattr(pdfs, "values") else list(pdfs)
    if not items:
        raise ValueError(f"{owner}: pdfs is empty; give at least one PDF2D")
    for p in items:
        if not isinstance(p, PDF2D):
            raise TypeError(f"{owner}: pdfs must be PDF2D objects, got {type(p).__name__}")
    first = items[0]
    for i, p in enumerate(items[1:], 1):
        if p.names != first.names or not first.same_grid(p):
            raise ValueError(f"{owner}: pdfs[{i}] is on another grid or of other parameters "
                             f"({p.names}) than pdfs[0] ({first.names}); build them with the "
                             "same bins")
    with np.errstate(divide="ignore"):
        logp = np.sum([np.log(p.density) for p in items], axis=0)
    top = np.max(logp)
    if not np.isfinite(top):
        raise ValueError(f"{owner}: the posteriors do not overlap anywhere on the grid")
    return PDF2D(first.x_edges, first.y_edges, np.exp(logp - top), first.names)


def _hpd_cell_levels(prob, fractions):
    """Cell-probability thresholds of the highest-density regions holding ``fractions``."""
    flat = np.sort(np.asarray(prob, dtype=float).ravel())[::-1]
    cum = np.cumsum(flat)
    cum /= cum[-1]
    return [float(flat[min(int(np.searchsorted(cum, f)), flat.size - 1)]) for f in fractions]


def _cdf_quantiles(edges, dens, q):
    """Quantiles of a piecewise-constant 1-D density on cells ``edges``."""
    cdf = np.concatenate([[0.0], np.cumsum(dens * np.diff(edges))])
    cdf /= cdf[-1]
    # strictly increasing for interp: drop the flat (empty) stretches' duplicates
    keep = np.concatenate([[True], np.diff(cdf) > 0])
    return np.interp(q, cdf[keep], edges[keep])


def pdf_summary(pdf):
    """Summary statistics of a :class:`PDF2D`.

    Means, standard deviations and the covariance are sums over the cell centres (midpoint
    rule); the marginal medians and 68% intervals (16th and 84th percentiles) invert the
    marginal cumulative distribution with the density constant within each cell.

    Parameters
    ----------
    pdf : PDF2D

    Returns
    -------
    dict
        ``{name: {"mean", "std", "median", "p16", "p84"}}`` for both parameters (in their
        units), plus ``"cov"`` (2 x 2 ndarray) and ``"corr"`` (the correlation coefficient).
    """
    if not isinstance(pdf, PDF2D):
        raise TypeError(f"pdf_summary: pdf must be a PDF2D, got {type(pdf).__name__}")
    p = pdf.probabilities()
    gx, gy = np.meshgrid(pdf.x, pdf.y)
    mx, my = float(np.sum(p * gx)), float(np.sum(p * gy))
    cxx = float(np.sum(p * (gx - mx) ** 2))
    cyy = float(np.sum(p * (gy - my) ** 2))
    cxy = float(np.sum(p * (gx - mx) * (gy - my)))
    out = {}
    for k, (name, edges, m, v) in enumerate(((pdf.names[0], pdf.x_edges, mx, cxx),
                                             (pdf.names[1], pdf.y_edges, my, cyy))):
        med, p16, p84 = _cdf_quantiles(edges, pdf.marginal(k), [0.5, 0.16, 0.84])
        out[name] = {"mean": m, "std": math.sqrt(v), "median": float(med), "p16": float(p16),
                     "p84": float(p84)}
    out["cov"] = np.array([[cxx, cxy], [cxy, cyy]])
    out["corr"] = cxy / math.sqrt(cxx * cyy) if cxx > 0 and cyy > 0 else float("nan")
    return out


# ------------------------------------------------------------------------------------------
# modellers' products
# ------------------------------------------------------------------------------------------
def image_residuals(model, theta, images, cosmology=None, **finder):
    """Observed against predicted image positions, one row per observed image.

    For each family the source is the unweighted barycentre of its observed images mapped to
    the source plane (as the image-plane likelihood does); every image of that source is found
    with the model's image finder (:func:`curling.io.predicted_images`), and the observed images
    are paired one-to-one with the predicted ones, closest pairs first.

    Parameters
    ----------
    model : curling.Model or curling.MassModel
        A Model is evaluated at ``theta`` (with its sampled cosmology); a MassModel at its own
        parameters (``theta=None``) in ``cosmology`` (default: fiducial).
    theta : array or mapping or None
        E.g. ``results.best_theta``.
    images : curling.Images
        The observed catalogue (families with redshifts, positions and sigma).
    cosmology : curling.Cosmology, optional
        Only with a MassModel.
    **finder
        Settings of the image finder (``domain``, ``cell``, ...).

    Returns
    -------
    astropy.table.Table
        Columns ``id``, ``family``, ``z``, ``x_obs``, ``y_obs``, ``x_pred``, ``y_pred``,
        ``dx = x_pred - x_obs``, ``dy``, ``residual`` (= ``hypot(dx, dy)``), ``sigma`` (arcsec),
        ``mu_pred`` (signed magnification of the predicted image). An observed image left
        without a predicted one has NaN predictions. ``meta``: ``rms`` (arcsec, the image-plane
        rms ``sqrt(mean(residual^2))`` over the paired images), ``chi2`` (``sum (residual /
        sigma)^2``), ``n_unpaired``, and ``n_predicted`` (family -> number of predicted images).
    """
    owner = "image_residuals"
    from .data.images import Images
    from .io import predicted_images
    if not isinstance(images, Images):
        raise TypeError(f"{owner}: images must be a curling.Images, got "
                        f"{type(images).__name__}")
    mass, cosmo = _mass_and_cosmology(model, theta, cosmology, owner)
    for f in images:
        if not f.z > mass.z_lens:
            raise ValueError(f"{owner}: images: family {f.name!r} has z = {f.z}, not behind the "
                             f"lens (z_lens = {mass.z_lens})")
    pred = predicted_images(mass, images, cosmo, **finder)
    rows, n_pred = [], {}
    for fam, (name, z, r) in zip(images, pred):
        n_pred[name] = len(r)
        no, npr = len(fam), len(r)
        d = np.hypot(fam.x[:, None] - r.x[None, :], fam.y[:, None] - r.y[None, :]) \
            if npr else np.zeros((no, 0))
        match = np.full(no, -1)
        order = np.argsort(d, axis=None)
        used_o, used_p = set(), set()
        for flat in order:
            i, j = divmod(int(flat), npr)
            if i in used_o or j in used_p:
                continue
            match[i] = j
            used_o.add(i)
            used_p.add(j)
            if len(used_o) == min(no, npr):
                break
        for i in range(no):
            j = match[i]
            xp, yp, mu = (r.x[j], r.y[j], r.mu[j]) if j >= 0 else (np.nan,) * 3
            dx, dy = xp - fam.x[i], yp - fam.y[i]
            rows.append((fam.ids[i], name, z, fam.x[i], fam.y[i], xp, yp, dx, dy,
                         math.hypot(dx, dy), fam.sigma[i], mu))
    from astropy.table import Table
    names = ("id", "family", "z", "x_obs", "y_obs", "x_pred", "y_pred", "dx", "dy", "residual",
             "sigma", "mu_pred")
    tab = Table(rows=rows, names=names, dtype=(str, str) + (float,) * 10)
    for c in names[3:11]:
        tab[c].unit = "arcsec"
    res = np.asarray(tab["residual"], dtype=float)
    ok = np.isfinite(res)
    tab.meta["rms"] = float(np.sqrt(np.mean(res[ok] ** 2))) if ok.any() else float("nan")
    tab.meta["chi2"] = float(np.sum((res[ok] / np.asarray(tab["sigma"])[ok]) ** 2))
    tab.meta["n_unpaired"] = int((~ok).sum())
    tab.meta["n_predicted"] = n_pred
    return tab


def uncertainty_maps(model, results, grid=None, z_s=10.0, n_draws=100, seed=0):
    """Median and 68% range of the convergence and magnification over posterior draws.

    The Hessian of the fixed components is computed once at ``D_ls/D_s = 1``; per draw only
    the freed components are evaluated and the sum is scaled by the draw's ``D_ls/D_s(z_s)``
    (its sampled cosmology). The draws are kept in float32 (``2 n_draws`` maps: 128 MB for 100
    draws on the 400 x 400 grid).

    Parameters
    ----------
    model : curling.Model
    results : curling.Results
    grid : curling.maps.Grid, optional
        Default :data:`DEFAULT_GRID`.
    z_s : float
        Source redshift (default 10).
    n_draws : int
        Number of posterior draws.
    seed : int or numpy Generator

    Returns
    -------
    dict
        ``kappa_median``, ``kappa_p16``, ``kappa_p84`` (convergence at ``z_s``) and
        ``mu_median``, ``mu_p16``, ``mu_p84`` (``|mu|``), each an ndarray of shape
        ``grid.shape`` (dimensionless), plus ``grid``, ``z_s``, ``n_draws``.
    """
    owner = "uncertainty_maps"
    split = _Split(model, results, owner)
    grid = _grid(grid, owner)
    z = _z_source(z_s, model.mass, owner)
    draws = _draws(results, n_draws, seed, owner)
    x, y = grid.x, grid.y
    zero = np.zeros(grid.shape)
    h_fixed = split.fixed.hessian(x, y, dls_ds=1.0) if split.fixed is not None \
        else (zero, zero, zero)
    kap = np.empty((draws.shape[0],) + grid.shape, dtype=np.float32)
    mu = np.empty_like(kap)
    for i, row in enumerate(draws):
        free, cosmo = split.at(row)
        f = model.mass.dls_ds(z, cosmo)
        if free is not None:
            hf = free.hessian(x, y, dls_ds=1.0)
            hxx, hxy, hyy = (a + b for a, b in zip(h_fixed, hf))
        else:
            hxx, hxy, hyy = h_fixed
        kap[i] = 0.5 * f * (hxx + hyy)
        det = (1.0 - f * hxx) * (1.0 - f * hyy) - (f * hxy) ** 2
        with np.errstate(divide="ignore"):
            mu[i] = np.abs(1.0 / det)
    out = {}
    for name, stack in (("kappa", kap), ("mu", mu)):
        q = np.quantile(stack, [0.5, 0.16, 0.84], axis=0).astype(float)
        out.update({f"{name}_median": q[0], f"{name}_p16": q[1], f"{name}_p84": q[2]})
    out.update(grid=grid, z_s=z, n_draws=int(draws.shape[0]))
    return out


def magnification_at(model, results, x, y, z_s, n_draws=200, seed=0):
    """Posterior median and 68% range of ``|mu|`` at given positions (e.g. a lensed SN).

    Parameters
    ----------
    model : curling.Model
    results : curling.Results
    x, y : float or array_like (same shape), arcsec
        Image-plane positions in Lenstool's frame.
    z_s : float
        Source redshift.
    n_draws : int
        Number of posterior draws (each with its own cosmology).
    seed : int or numpy Generator

    Returns
    -------
    dict
        ``median``, ``p16``, ``p84`` (``|mu|``, dimensionless, the shape of ``x``), ``draws``
        (shape ``(n_draws,) + x.shape``), ``x``, ``y``, ``z_s``.
    """
    owner = "magnification_at"
    _check_model_obj(model, owner)
    _check_results(results, owner)
    missing = [n for n in model.param_names if n not in results.param_names]
    if missing:
        raise ValueError(f"{owner}: results have no samples of the model's free parameters "
                         f"{missing}")
    try:
        xa = np.asarray(x, dtype=float)
        ya = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: x and y must be numbers (arcsec), got {x!r}, {y!r}") from None
    if xa.shape != ya.shape:
        raise ValueError(f"{owner}: x has shape {xa.shape} but y has {ya.shape}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise ValueError(f"{owner}: x and y must be finite (arcsec)")
    z = _z_source(z_s, model.mass, owner)
    draws = _draws(results, n_draws, seed, owner)
    idx = [results.param_names.index(n) for n in model.param_names]
    vals = np.empty((draws.shape[0],) + xa.shape)
    for i, row in enumerate(draws):
        mass, cosmo = model.mass_at(row[idx])
        vals[i] = np.abs(mass.magnification(xa, ya, z, cosmology=cosmo))
    q = np.quantile(vals, [0.5, 0.16, 0.84], axis=0)
    return {"median": q[0], "p16": q[1], "p84": q[2], "draws": vals, "x": xa, "y": ya,
            "z_s": z}


def hff_products(model, theta, grid, path_prefix, ra, dec, overwrite=True):
    """Write the HFF-style FITS maps ``kappa``, ``gamma``, ``alpha_x``, ``alpha_y``.

    The maps are normalised to ``D_ls/D_s = 1`` (:func:`curling.maps.hff_maps`; at a source
    with distance ratio ``f``, ``mu = 1/((1 - f kappa)^2 - (f gamma)^2)`` and the deflection is
    ``f alpha``) and written with a North-up / East-left WCS (:func:`curling.io.write_fits_map`,
    atomically) to ``<path_prefix>_<name>.fits``.

    Parameters
    ----------
    model : curling.Model or curling.MassModel
        A Model at ``theta`` (e.g. ``results.best_theta``) or a MassModel (``theta=None``). The
        maps at ``D_ls/D_s = 1`` do not depend on the sampled cosmology.
    theta : array, mapping or None
    grid : curling.maps.Grid or None
        Default :data:`DEFAULT_GRID`.
    path_prefix : str or os.PathLike
        E.g. ``"out/a2744_curling"``; its directory must exist.
    ra, dec : float, deg
        Sky position of the cluster reference point (``cluster.spec.ra``, ``.dec``).
    overwrite : bool
        Replace existing files (default True).

    Returns
    -------
    dict str -> pathlib.Path
        ``{"kappa": ..., "gamma": ..., "alpha_x": ..., "alpha_y": ...}``.
    """
    owner = "hff_products"
    from .io import write_fits_map
    grid = _grid(grid, owner)
    mass, _ = _mass_and_cosmology(model, theta, None, owner)
    if not isinstance(path_prefix, (str, os.PathLike)) or not os.fspath(path_prefix):
        raise ValueError(f"{owner}: path_prefix must be a non-empty path, got {path_prefix!r}")
    prefix = os.fspath(path_prefix)
    maps = hff_maps(mass, grid)
    out = {}
    for name in HFF_FILES:
        path = Path(f"{prefix}_{name}.fits")
        write_fits_map(path, maps[name], grid, ra, dec, quantity=name, z_lens=mass.z_lens,
                       dls_ds=1.0, overwrite=overwrite)
        out[name] = path
    return out
