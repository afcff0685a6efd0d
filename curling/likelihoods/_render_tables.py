"""The profile tables of the proven fast render (docs/likelihoods.md, "Speed and exactness"): the
curvature bounds of the Sérsic profiles on the radial tables' nodes and the tables a source pack
needs (:mod:`curling.likelihoods._fast_render`)."""
from __future__ import annotations

import math

import numpy as np

from ..kernels import sersic_tables as _kt

__all__ = ["curvature_table", "source_tables"]


def curvature_table(pack, rmax, n_table):
    """``sup_{R >= R_i} (|I''(R)| + |I'(R)|/R)`` at the nodes ``R_i = rmax (i/N)^2`` of
    :meth:`curling.sources.SersicPack.radial_tables` (e-/s/arcsec^4).

    ``||Hess_beta I|| <= (|I''| + |I'|/R) / q^2`` for ``I(R)``, R the elliptical radius (its
    Hessian lies between 0 and ``diag(1, 1/q^2)/R``). Outside the core, with ``x = R/R_e``,
    ``m = 1/n``: ``|I''| + |I'|/R = I b m x^(m-2) (b m x^m + 2 - m) / R_e^2``, decreasing in R
    for ``n >= 1`` (its logarithmic derivative is at most ``-b m x^(m-1) + (2m - 2)/x``); in the
    core (``I = cap0 + cap1 (1 - R^2/core^2)``) the Hessian is ``-2 cap1 diag(1, 1/q^2)/core^2``.
    Sources with ``n < 1`` get inf (no curvature bound: the renderer uses the first-order one).

    Parameters
    ----------
    pack : SersicPack
    rmax : 1-D array (nsrc,), arcsec
        Last node of each source's table.
    n_table : int
        N.

    Returns
    -------
    hsup : 2-D array (nsrc, N + 1), e-/s/arcsec^4
    """
    N = int(n_table)
    frac = (np.arange(N + 1) / N) ** 2
    out = np.empty((len(pack), N + 1))
    rc = float(pack.core)
    for k, s in enumerate(pack.sources):
        n, b, re = s.n, float(pack.b[k]), s.r_eff
        amp = float(pack.amp[k])
        rt = s.truncation_radius(pack.truncation) if pack.truncation > 0 else math.inf
        if n < 1.0:
            out[k] = math.inf
            continue
        m = 1.0 / n

        def h(r):
            with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
                x = np.asarray(r, dtype=float) / re
                v = amp * np.exp(-b * x ** m) * b * m * x ** (m - 2.0) * (b * m * x ** m + 2.0 - m) / re ** 2
            return np.where(np.isnan(v), math.inf, v)

        R = rmax[k] * frac
        v = h(np.maximum(R, rc))
        if rc > 0:
            v = np.where(R < rc, np.maximum(v, 2.0 * float(pack.cap1[k]) / rc ** 2), v)
        v = np.where(R >= rt, 0.0, v)
        out[k] = v * (1.0 + 1e-12)
    return out


def _cells(n, side):
    """First and last pixel index of each run of ``side`` pixels along an axis of ``n``."""
    first = np.arange((n + side - 1) // side) * side
    return first, np.minimum(first + side, n) - 1


def source_tables(pack, n_table):
    """The profile tables the fast render needs for ``pack`` (compiled:
    :func:`curling.kernels.sersic_tables.profile_tables`, the values of
    :meth:`~curling.sources.SersicPack.radial_tables` and :func:`curvature_table`).

    Parameters
    ----------
    pack : SersicPack
    n_table : int
        Nodes of the radial tables.

    Returns
    -------
    tuple ``(rmax, table, gsup, rtrunc, hsup, jump)``
        :meth:`curling.sources.SersicPack.radial_tables`, :func:`curvature_table` and the light
        at the truncation radius (e-/s/arcsec^2; 0 when not truncated).
    """
    N = int(n_table)
    k = len(pack)
    rmax, rtrunc = np.empty(k), np.empty(k)
    table, gsup, hsup = np.empty((k, N + 1)), np.empty((k, N + 1)), np.empty((k, N + 1))
    rc = float(pack.core)
    for j, s in enumerate(pack.sources):
        n, b, re = float(s.n), float(pack.b[j]), float(s.r_eff)
        rt = s.truncation_radius(pack.truncation) if pack.truncation > 0 else math.inf
        rtrunc[j] = rt
        rmax[j] = rt if math.isfinite(rt) else re * (1.0 + 700.0 / b) ** n
        _kt.profile_tables(n, b, re, float(pack.amp[j]), rc, float(pack.cap0[j]),
                           float(pack.cap1[j]), rt, rmax[j], N, table[j], gsup[j], hsup[j])
    jump = np.where(np.isfinite(rtrunc), pack.truncation * pack.i_e, 0.0)
    return tuple(np.ascontiguousarray(a) for a in (rmax, table, gsup, rtrunc, hsup, jump))


def _sample_into(out, pix, tx, ty, ax, ay, dls, pack, s, ps, split):
    """``out[:, pix]``: the pixels ``pix`` sampled s x s at the rays given (sub-pixel-major),
    the summed light into row 0 or (``split``: ``pack`` is then the list of the single-source
    packs) source k into row k."""
    from ..simulate import render_pixels
    if not split:
        out[0, pix] = render_pixels(tx, ty, ax, ay, dls, pack, s, ps)
        return
    for k, q in enumerate(pack):
        out[k, pix] = render_pixels(tx, ty, ax, ay, dls[k:k + 1], q, s, ps)
