"""The built-in corner plot of one posterior (:meth:`curling.Results.corner` when the
``corner`` package is missing) and the weighted quantiles it and the results use."""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["weighted_quantile", "simple_corner"]


def weighted_quantile(x: Any, q: Any, weights: Any = None) -> np.ndarray:
    """Quantiles ``q`` (in [0, 1]) of the 1-D samples ``x`` with optional weights.

    With weights, the quantile is the linear interpolation of the weighted empirical CDF taken
    at the centres of the samples' weight intervals (equal weights give ``np.quantile``'s
    'hazen' definition).
    """
    x = np.asarray(x, dtype=float)
    q = np.atleast_1d(np.asarray(q, dtype=float))
    if weights is None:
        return np.quantile(x, q)
    w = np.asarray(weights, dtype=float)
    order = np.argsort(x)
    xs, ws = x[order], w[order]
    cdf = (np.cumsum(ws) - 0.5 * ws) / ws.sum()
    return np.interp(q, cdf, xs)



def simple_corner(samples, weights, names, truths):
    """Histograms and 68/95% contours of weighted samples with truth lines; few ticks, rotated,
    on the outer axes only, so that labels never overlap (the look of the corner package).

    Parameters
    ----------
    samples : array (n, k)
        Posterior samples, in the parameters' own units.
    weights : array (n,) or None
        Sample weights (None: equal).
    names : sequence of str
        The k parameter names (axis labels).
    truths : sequence of float or None
        Values drawn as lines (None or NaN entries: no line).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    k = len(names)
    w = weights
    lo, hi = np.nanpercentile(samples, [0.5, 99.5], axis=0)
    pad = 0.05 * np.where(hi > lo, hi - lo, 1.0)
    lims = np.stack([lo - pad, hi + pad], axis=1)
    fig = Figure(figsize=(max(4.0, 2.0 * k), max(4.0, 2.0 * k)))
    axes = fig.subplots(k, k, squeeze=False)
    fig.subplots_adjust(left=0.12, bottom=0.12, right=0.97, top=0.97, wspace=0.06, hspace=0.06)
    truth = (np.full(k, np.nan) if truths is None
             else np.asarray([np.nan if t is None else t for t in truths], dtype=float))
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            xi = samples[:, j]
            if i == j:
                ax.hist(xi, bins=30, range=lims[j], weights=w, histtype="step", color="k")
                q = weighted_quantile(xi, [0.16, 0.5, 0.84], w)
                for v in q:
                    ax.axvline(v, color="k", ls="--", lw=0.8)
                ax.set_yticks([])
                ax.set_title(f"{names[j]} = {q[1]:.3g}"
                             f"$^{{+{q[2] - q[1]:.2g}}}_{{-{q[1] - q[0]:.2g}}}$", fontsize=7)
            else:
                _contours(ax, xi, samples[:, i], w, lims[j], lims[i])
                if np.isfinite(truth[i]):
                    ax.axhline(truth[i], color="C0", lw=1)
                ax.set_ylim(lims[i])
            if np.isfinite(truth[j]):
                ax.axvline(truth[j], color="C0", lw=1)
            ax.set_xlim(lims[j])
            ax.xaxis.set_major_locator(MaxNLocator(3, prune="both"))
            if i != j:
                ax.yaxis.set_major_locator(MaxNLocator(3, prune="both"))
            if i == k - 1:
                ax.set_xlabel(names[j])
                ax.tick_params(axis="x", labelrotation=45, labelsize=7)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(names[i])
                ax.tick_params(axis="y", labelrotation=45, labelsize=7)
            elif i != j:
                ax.set_yticklabels([])
    return fig


def _contours(ax, x, y, w, xlim, ylim, bins=30):
    """68% and 95% highest-density contours of weighted samples, over a grey 2-D histogram."""
    from scipy.ndimage import gaussian_filter
    h, xe, ye = np.histogram2d(x, y, bins=bins, range=[xlim, ylim], weights=w)
    h = gaussian_filter(h, 1.0)                 # one-bin smoothing, as the corner package does
    ax.pcolormesh(xe, ye, h.T, cmap="Greys", shading="flat", alpha=0.6)
    flat = np.sort(h.ravel())[::-1]
    if flat.sum() <= 0:
        return
    cum = np.cumsum(flat) / flat.sum()
    levels = sorted({float(flat[min(np.searchsorted(cum, f), flat.size - 1)]) for f in (0.95, 0.68)})
    if len(levels) == 2 and levels[0] < levels[1] and levels[0] > 0:
        xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
        ax.contour(xc, yc, h.T, levels=levels, colors="k", linewidths=0.8)
