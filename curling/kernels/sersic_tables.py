"""Compiled radial tables of cored, truncated Sérsic profiles: the inputs of the fast render's
bounds (:mod:`curling.kernels.fast_render`), rebuilt at every call when the source shapes are
free parameters.

The definitions (and the NumPy reference) are :meth:`curling.sources.SersicPack.radial_tables`
and :func:`curling.likelihoods._fast_render.curvature_table`: nodes ``R_i = R_max (i/N)^2``;
``table[i] = I(R_i)``; ``gsup[i] >= sup_{R >= R_i} |I'(R)|``; ``hsup[i] >= sup_{R >= R_i}
(|I''(R)| + |I'(R)|/R)`` (inf for ``n < 1``), 0 at and beyond the truncation radius.
"""
import math

from ._jit import jit

__all__ = ["profile_tables"]


@jit
def _slope(r, amp, b, m, re, n):
    """|I'(r)| of the Sérsic part ``amp exp(-b (r/re)^m)``, m = 1/n (e-/s/arcsec^3)."""
    if r > 0.0:
        x = (r / re) ** m
        return amp * math.exp(-b * x) * (b * m) * x / r
    if n < 1.0:
        return 0.0
    if n == 1.0:
        return amp * b / re
    return math.inf


@jit
def _curv(r, amp, b, m, re):
    """|I''(r)| + |I'(r)|/r of the Sérsic part for n >= 1 (e-/s/arcsec^4; inf at r = 0 unless
    finite)."""
    if r <= 0.0:
        return math.inf
    x = r / re
    xm = x ** m
    v = amp * math.exp(-b * xm) * b * m * x ** (m - 2.0) * (b * m * xm + 2.0 - m) / (re * re)
    if v != v:
        return math.inf
    return v


@jit
def profile_tables(n, b, re, amp, rc, c0, c1, rt, rmax, N, table, gsup, hsup):
    """Fill one source's tables at the nodes ``R_i = rmax (i/N)^2``, i = 0..N.

    Parameters
    ----------
    n, b : float
        Sérsic index and b_n.
    re : float, arcsec
        Effective radius.
    amp : float, e-/s/arcsec^2
        ``I_e e^(b_n)``.
    rc : float, arcsec
        Core radius (0: no core).
    c0, c1 : float, e-/s/arcsec^2
        The core cap ``I = c0 + c1 (1 - R^2/rc^2)`` for R < rc.
    rt : float, arcsec
        Truncation radius (inf: none).
    rmax : float, arcsec
        Last node.
    N : int
    table, gsup, hsup : 1-D float64 arrays (N + 1,), outputs
        e-/s/arcsec^2, e-/s/arcsec^3, e-/s/arcsec^4.
    """
    m = 1.0 / n
    peak = re * ((1.0 - n) / b) ** n if n < 1.0 else 0.0
    gpeak = _slope(peak, amp, b, m, re, n) if peak > 0.0 else 0.0
    cap_g = 2.0 * c1 / rc if rc > 0.0 else 0.0
    cap_h = 2.0 * c1 / (rc * rc) if rc > 0.0 else 0.0
    for i in range(N + 1):
        fr = i / N
        R = rmax * (fr * fr)
        if rc > 0.0 and R < rc:
            table[i] = c0 + c1 * (1.0 - (R / rc) ** 2)
        else:
            table[i] = amp * math.exp(-b * (R / re) ** m)
        lo = max(R, rc)
        # sup |I'| over [R, inf): the Sérsic slope is unimodal (peak at R* for n < 1)
        if peak > 0.0 and lo <= peak:
            gs = gpeak
        else:
            gs = _slope(lo, amp, b, m, re, n)
        if rc > 0.0 and R < rc:
            gs = max(gs, cap_g)
        gsup[i] = gs
        if n < 1.0:
            hs = math.inf
        else:
            hs = _curv(lo, amp, b, m, re)
            if rc > 0.0 and R < rc:
                hs = max(hs, cap_h)
            if R >= rt:
                hs = 0.0
            hs = hs * (1.0 + 1e-12)
        hsup[i] = hs
