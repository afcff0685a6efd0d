"""Numba kernels of the Sérsic surface brightness and of its ray-traced images.

Everything here takes float64 arrays and floats; nothing knows of curling's objects. Many sources
are one *struct of arrays* (``x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core,
cap0, cap1``, one entry per source, see :data:`PACK_FIELDS` and
:class:`curling.sources.SersicPack`).

Profile
-------
With the source frame rotated by phi (x' along the major axis) and the squared elliptical radius in
units of the half-light semi-major axis ``u = (x'^2 + (y'/q)^2) / R_e^2``::

    I = I_e exp(-b_n [(R/R_e)^(1/n) - 1]) = amp * exp(-b * u^c),   amp = I_e e^b,  c = 1/(2n),

except inside the optional flux-conserving core ``u < u_core``, where
``I = cap0 + cap1 (1 - u/u_core)`` (see :meth:`curling.sources.Sersic.core_cap`; ``u_core = 0``:
none).

Speed
-----
``u^c = exp(c log u)`` and the outer ``exp`` cost two libm calls per sample (~13 ns) that LLVM cannot
vectorise (Numba has no vector math library here). The kernels therefore use their own ``log`` and
``exp`` written in plain arithmetic on arrays (exponent/mantissa split through an int64 view of the
buffer, Cody-Waite reduction, Taylor polynomials): LLVM vectorises them, ~4-7 ns per sample and
source on one core for the whole profile. Relative error of the profile: < 1e-14 plus the
conditioning of exp (tested against ``numpy.exp``/``numpy.log``); ``exp`` arguments are clamped
to [-708, 709], so an intensity below ``amp e^-708`` is returned as
``amp e^-708`` (< 1e-300 relative, i.e. zero for every purpose).

Truncation
----------
Samples with ``u >= u_trunc`` (source-plane elliptical radius beyond the truncation radius) get no
light. The caller chooses ``u_trunc`` so that the intensity there is a fraction ``t`` of ``I_e``
(``u_trunc = (1 + ln(1/t)/b)^(2n)``): each skipped sample would have contributed less than
``t I_e``, so a pixel loses at most ``t I_e A_pix`` per source, and the flux lost by a source (before
lensing) is the fraction ``Q(2n, b + ln(1/t))`` of its total (``Q = scipy.special.gammaincc``).
The test runs per block of :data:`BLOCK` consecutive samples: a block none of whose samples falls
inside the truncation radius costs only the lens equation and the radius (~1 ns per sample).
``u_trunc = inf`` is the brute-force evaluation.

Layout
------
The renderer works on *pixel-major* sub-pixel arrays: the ``nsub = s*s`` sub-pixels of pixel ``p``
are the consecutive entries ``p*nsub ... p*nsub + nsub - 1`` (see
:func:`curling.data.pixels.pixel_grid`), so a pixel's mean is a contiguous sum.
"""
import math

import numpy as np
from numba import prange

# the polynomial log/exp below run under the fused multiply-add policies of _jit (pjit_fma,
# jit_fma): half the cost, the profile within 1e-14 of numpy (tests/test_sources.py)
from ._jit import ijit, jit_fma, pjit_fma

#: sub-pixels handled together by one task step (scratch stays in L1/L2)
CHUNK = 2048
#: granularity of the truncation test (consecutive samples)
BLOCK = 64
#: parallel tasks per call (each allocates its scratch once and takes every NTASK-th chunk, which
#: balances the load when the light sits in a few image regions)
NTASK = 32

PACK_FIELDS = ("x0", "y0", "cos_p", "sin_p", "inv_q", "inv_re2", "c", "b", "amp", "u_trunc",
               "u_core", "cap0", "cap1")

_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that k * LN2_HI is exact for |k| < 2^21
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.4426950408889634
_SQRT2 = 1.4142135623730951
_MANT = 0x000FFFFFFFFFFFFF
_ONE_BITS = 0x3FF0000000000000


@ijit
def _radius_range(tx, ty, f, ax, ay, x0, y0, cos_p, sin_p, inv_q, rho):
    """Elliptical radius (arcsec) of the ray-traced point ``(tx - f ax, ty - f ay)`` in a source
    centred at ``(x0, y0)`` (position angle cosine/sine, axis ratio ``1/inv_q``), and its range
    ``[rlo, rhi]`` over a source-plane disc of radius ``rho`` around the point.

    Returns
    -------
    rc, rlo, rhi : float, arcsec
    """
    dx = (tx - f * ax) - x0
    dy = (ty - f * ay) - y0
    xp = cos_p * dx + sin_p * dy
    yp = (cos_p * dy - sin_p * dx) * inv_q
    rc = math.sqrt(xp * xp + yp * yp)
    rr = rho * inv_q
    return rc, max(0.0, rc - rr), rc + rr


# --------------------------------------------------------------------------------------------
# scalar pieces of the vectorisable log and exp
# --------------------------------------------------------------------------------------------


@ijit
def _log_me(m, e):
    """ln(m 2^e) for m in [1, 2): ln m = 2 atanh(f), f = (m - 1)/(m + 1), after folding m into
    [sqrt(1/2), sqrt(2)) (|f| <= 0.1716, series to f^19: truncation < 1e-17)."""
    big = m > _SQRT2
    m = m * 0.5 if big else m
    e = e + 1.0 if big else e
    f = (m - 1.0) / (m + 1.0)
    f2 = f * f
    p = 1.0 / 19.0
    p = p * f2 + 1.0 / 17.0
    p = p * f2 + 1.0 / 15.0
    p = p * f2 + 1.0 / 13.0
    p = p * f2 + 1.0 / 11.0
    p = p * f2 + 1.0 / 9.0
    p = p * f2 + 1.0 / 7.0
    p = p * f2 + 1.0 / 5.0
    p = p * f2 + 1.0 / 3.0
    p = p * f2 + 1.0
    return e * _LN2_HI + (e * _LN2_LO + 2.0 * f * p)


@ijit
def _exp_parts(x):
    """exp(x) = p * 2^k: returns p (exp of the reduced argument, |r| <= ln2/2, Taylor to r^13:
    truncation < 2e-17) and the IEEE bits of 2^k. x is clamped to [-708, 709]."""
    x = max(x, -708.0)
    x = min(x, 709.0)
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return p, (np.int64(k) + 1023) << 52


# --------------------------------------------------------------------------------------------
# one source over a block of samples (all arrays are slices starting at 0 of the same length)
# --------------------------------------------------------------------------------------------
@ijit
def _profile_block(u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, acc,
                   amp, b, c, ut, uc, cap0, cap1):
    """acc += amp exp(-b u^c) where uc <= u < ut, and the core cap0 + cap1 (1 - u/uc) where
    u < uc (u = squared elliptical radius / R_e^2, >= 0).

    Five short loops, each vectorised by LLVM (a loop may read a buffer through one dtype view
    only, else the runtime alias checks fail and the loop runs scalar)."""
    n = u.size
    # exponent and mantissa of u (u = 0 gives e = -1023, m = 1: u^c ~ 2^(-1023 c), I = amp)
    for i in range(n):
        bt = ubits[i]
        ebuf[i] = np.float64((bt >> 52) - 1023)
        mbits[i] = (bt & _MANT) | _ONE_BITS
    # c ln u
    for i in range(n):
        pa[i] = c * _log_me(mf[i], ebuf[i])
    # w = u^c = exp(c ln u) = pa * 2^k1
    for i in range(n):
        p, kb = _exp_parts(pa[i])
        pa[i] = p
        k1bits[i] = kb
    # exp(-b w) = pb * 2^k2
    for i in range(n):
        p, kb = _exp_parts(-b * (pa[i] * k1f[i]))
        pb[i] = p
        k2bits[i] = kb
    for i in range(n):
        ui = u[i]
        v = amp * (pb[i] * k2f[i])
        v = v if ui >= uc else cap0 + cap1 * (1.0 - ui / uc)
        acc[i] += v if ui < ut else 0.0


@ijit
def _radius_block(tx, ty, ax, ay, f, x0, y0, ct, st, iq, ire2, u):
    """u = squared elliptical radius (units of R_e^2) of beta = theta - f alpha about a source."""
    for i in range(tx.size):
        dx = (tx[i] - f * ax[i]) - x0
        dy = (ty[i] - f * ay[i]) - y0
        xp = ct * dx + st * dy
        yp = (ct * dy - st * dx) * iq
        u[i] = (xp * xp + yp * yp) * ire2


@ijit
def _count_inside(u, ut):
    cnt = 0
    for i in range(u.size):
        cnt += 1 if u[i] < ut else 0
    return cnt


@ijit
def _sources_chunk(tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp,
                   u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits,
                   k2f, acc):
    """acc[:n] = sum over sources of I_k(theta - dlsds_k alpha) on one chunk of n samples."""
    n = tx.size
    for i in range(n):
        acc[i] = 0.0
    for k in range(x0.size):
        uk = u[:n]
        _radius_block(tx, ty, ax, ay, dlsds[k], x0[k], y0[k], cos_p[k], sin_p[k], inv_q[k],
                      inv_re2[k], uk)
        ut = u_trunc[k]
        # evaluate maximal runs of consecutive blocks that have a sample inside the truncation
        j0 = 0
        while j0 < n:
            j1 = j0
            while j1 < n and _count_inside(u[j1:min(n, j1 + BLOCK)], ut) > 0:
                j1 = min(n, j1 + BLOCK)
            if j1 > j0:
                _profile_block(u[j0:j1], ubits[j0:j1], ebuf[j0:j1], mbits[j0:j1], mf[j0:j1],
                               pa[j0:j1], k1bits[j0:j1], k1f[j0:j1], pb[j0:j1], k2bits[j0:j1],
                               k2f[j0:j1], acc[j0:j1], amp[k], b[k], c[k], ut, u_core[k],
                               cap0[k], cap1[k])
                j0 = j1
            else:
                j0 = min(n, j0 + BLOCK)


@ijit
def _scratch(n):
    u = np.empty(n)
    ebuf = np.empty(n)
    mf = np.empty(n)
    pa = np.empty(n)
    k1f = np.empty(n)
    pb = np.empty(n)
    k2f = np.empty(n)
    acc = np.empty(n)
    return (u, u.view(np.int64), ebuf, mf.view(np.int64), mf, pa, k1f.view(np.int64), k1f,
            pb, k2f.view(np.int64), k2f, acc)


# --------------------------------------------------------------------------------------------
# drivers
# --------------------------------------------------------------------------------------------
@pjit_fma
def render_sersic(tx, ty, ax, ay, dlsds, nsub, area, x0, y0, cos_p, sin_p, inv_q, inv_re2, c,
                  b, amp, u_trunc, u_core, cap0, cap1, out):
    """Add the ray-traced image of Sérsic sources to ``out`` (e-/s per pixel).

    ``out[p] += area / nsub * sum_{j < nsub} sum_k I_k(theta_j - dlsds_k alpha_j)`` over the
    ``nsub`` sub-pixels ``j = p*nsub ... p*nsub + nsub - 1`` of pixel ``p``.

    Parameters
    ----------
    tx, ty : 1-D float64 arrays (npix * nsub,), arcsec
        Image-plane sub-pixel centres, pixel-major.
    ax, ay : 1-D float64 arrays (npix * nsub,), arcsec
        Deflection at the sub-pixels for D_ls/D_s = 1.
    dlsds : 1-D float64 array (nsrc,)
        D_ls/D_s of each source.
    nsub : int
        Sub-pixels per pixel (s*s).
    area : float, arcsec^2
        Pixel area.
    x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1 : 1-D float64
        arrays (nsrc,)
        Source pack (:data:`PACK_FIELDS`): centre (arcsec), cos/sin of the position angle,
        1/q, 1/R_e^2 (arcsec^-2), 1/(2n), b_n, I_e e^b_n (e-/s/arcsec^2), the truncation
        ``(R_t/R_e)^2`` (inf: none), the core ``(r_c/R_e)^2`` (0: none) and the core's
        coefficients (e-/s/arcsec^2).
    out : 1-D float64 array (npix,), e-/s per pixel
        Accumulator, modified in place.
    """
    npix = out.size
    ppc = max(1, CHUNK // nsub)  # pixels per chunk
    nchunk = (npix + ppc - 1) // ppc
    ntask = min(nchunk, NTASK)
    scale = area / nsub
    for t in prange(ntask):
        u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, acc = _scratch(ppc * nsub)
        for ch in range(t, nchunk, ntask):
            p0 = ch * ppc
            p1 = min(npix, p0 + ppc)
            s0 = p0 * nsub
            s1 = p1 * nsub
            _sources_chunk(tx[s0:s1], ty[s0:s1], ax[s0:s1], ay[s0:s1], dlsds, x0, y0, cos_p,
                           sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, u, ubits,
                           ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, acc)
            for p in range(p1 - p0):
                tot = 0.0
                for j in range(p * nsub, (p + 1) * nsub):
                    tot += acc[j]
                out[p0 + p] += scale * tot


@pjit_fma
def intensity_sersic(bx, by, x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core,
                     cap0, cap1, out):
    """Add the summed surface brightness of Sérsic sources at source-plane points to ``out``.

    Parameters
    ----------
    bx, by : 1-D float64 arrays, arcsec
        Source-plane positions.
    x0 ... cap1 : 1-D float64 arrays (nsrc,)
        Source pack, see :func:`render_sersic`.
    out : 1-D float64 array, e-/s/arcsec^2
        Accumulator, modified in place.
    """
    n = bx.size
    nchunk = (n + CHUNK - 1) // CHUNK
    ntask = min(nchunk, NTASK)
    zero = np.zeros(x0.size)
    for t in prange(ntask):
        u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, acc = _scratch(CHUNK)
        for ch in range(t, nchunk, ntask):
            i0 = ch * CHUNK
            i1 = min(n, i0 + CHUNK)
            # alpha := beta with a zero distance ratio: beta - 0 * beta = beta exactly
            _sources_chunk(bx[i0:i1], by[i0:i1], bx[i0:i1], by[i0:i1], zero, x0, y0, cos_p,
                           sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, u, ubits,
                           ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, acc)
            for i in range(i1 - i0):
                out[i0 + i] += acc[i]


@jit_fma
def log_exp_check(x, out_log, out_exp):
    """The kernels' own ``log(x)`` and ``exp(-x)`` (for x >= 0), for tests."""
    for i in range(x.size):
        bt = x[i:i + 1].view(np.int64)[0]
        e = np.float64((bt >> 52) - 1023)
        m = np.array([(bt & _MANT) | _ONE_BITS]).view(np.float64)[0]
        out_log[i] = _log_me(m, e)
        p, kb = _exp_parts(-x[i])
        out_exp[i] = p * np.array([kb]).view(np.float64)[0]


@ijit
def _tab_index(r, rmax, ntab):
    """floor(N sqrt(r / rmax)) (node i is at rmax (i/N)^2), as a float (may exceed N)."""
    return math.floor(ntab * math.sqrt(r / rmax))
