"""Compiled steps of the proven fast render of the pixelated likelihood (the Python side is
:mod:`curling.likelihoods._fast_render`; the bounds are derived in docs/likelihoods.md, "Speed and
exactness").

The image is cut into square blocks of pixels. :func:`classify_blocks` decides per block, from one
exact ray at its reference pixel and bounds of the free deflection on the block, whether

* **empty** (state 0): no sub-pixel of the block can see more than ``tol`` of light (the largest
  light any source has on the disc that holds the block's rays), so its pixels are 0;
* **constant** (state 3): the light of every source varies by at most ``2 tol`` (summed) over
  that disc, so every pixel takes the middle of the range, with half the range as its bound;
* **passed** (state 1): every pixel of the block may take the light at its centre;
* **per pixel** (state 2): each pixel gets its own bound.

:func:`render_blocks` then visits only the non-empty blocks: the free deflection interpolated
(bicubic) at their pixel centres, the light there, the per-pixel bound of the state-2 blocks and,
for the pixels whose centre sample is not close enough, the ``s x s`` sub-pixel sampling with the
interpolated deflection where that is within ``tol`` (else they are flagged for the exact pass).
Empty blocks cost nothing beyond :func:`classify_blocks`, so the cost follows the lensed light
rather than the image size.

Every block is written by one task and its pixels in a fixed order: the results do not depend on
the number of threads.
"""
import math

import numpy as np
from numba import prange

from ._jit import ijit, jit, jit_fma, pjit, pjit_fma
from .interp import _w4
from .sersic import NTASK, _radius_range, _scratch, _sources_chunk, _tab_index

__all__ = ["classify_blocks", "classify_tiles", "render_blocks", "mark_nodes", "mark_fine", "EMPTY",
           "PASSED", "PER_PIXEL", "CONSTANT"]

EMPTY = 0
PASSED = 1
PER_PIXEL = 2
CONSTANT = 3

#: samples per chunk of the Sérsic evaluations inside a block
_CH = 1024


@ijit
def _bracket(rlo, rhi, rm, rt, ntab, table, gsup, hsup, k):
    """Table bounds over the radii [rlo, rhi]: ``up >= I(R) >= low``, ``gs >= sup |I'|`` and
    ``hs >= sup |I''| + |I'|/R`` over R >= rlo (tables of ``curvature_table``)."""
    ilo = _tab_index(rlo, rm, ntab) - 1.0
    if ilo < 0.0:
        ilo = 0.0
    if ilo >= ntab:
        ilo = float(ntab)
    il = int(ilo)
    up = table[k, il]
    gs = gsup[k, il]
    hs = hsup[k, il]
    ihi = _tab_index(rhi, rm, ntab) + 2.0
    low = table[k, int(ihi)] if (ihi <= ntab and rhi < rt) else 0.0
    return up, low, gs, hs


@jit
def classify_blocks(bx, by, axr, ayr, brad, bspread, bmfix, bc2, btol, blk_m1, blk_m2, blk_e, h,
                    q2, q4, dlsds, x0, y0, cos_p, sin_p, inv_q, rcore, rmax, table, gsup, hsup,
                    rtrunc, area, bstate, bbound, bval):
    """State and common bound of each block (module docstring).

    Block b has its reference point ``theta_B = (bx, by)[b]`` (a pixel centre) with the exact
    deflection ``(axr, ayr)[b]`` (D_ls/D_s = 1). In the plane of source k (distance ratio f)
    every exact sub-pixel position of the block lies within ``rho0 = brad (1 + f M1) + f
    bspread`` of the exact ``beta_B`` (``brad = max |theta_j - theta_B|``, ``bspread = max
    |alpha_fix(theta_j) - alpha_fix(theta_B)|`` over the block's sub-pixels, M1 >= the free
    Hessian's norm on the block), and every computed pixel centre (free part interpolated with
    error at most E) within ``rho0 + f E``.

    * Empty: ``area sum_k up_k <= btol`` with ``up_k`` the largest light of source k over the
      disc ``rho0`` (0 beyond the truncation): the pixels are 0 and ``bbound = area sum_k up_k``.
    * Constant: ``area sum_k (up_k - low_k) / 2 <= btol`` with ``low_k`` the smallest light of
      source k over the disc ``rho0``: every pixel's value (the mean of the light at its exact
      sub-pixel rays, all in the disc) lies in ``area [low_k, up_k]`` for each source, so the
      pixel takes ``bval[k] = area (up_k + low_k) / 2`` of source k and ``bbound = area sum_k
      (up_k - low_k) / 2``.
    * Passed: the centre-sample bound of every pixel, with each pixel quantity replaced by its
      block maximum (``||1 - f J_n|| <= 1 + f M1``, ``W <= ((1 + f M1) sqrt(q2) + f
      sqrt(c2))^2``, distance to the nearest node ``<= h/sqrt(2)``) and the profile bounds taken
      on the disc ``rho0 + f E``, is at most ``btol``; ``bbound`` is that bound.
    * Per pixel otherwise (``bbound`` = inf).

    Parameters
    ----------
    bx, by, axr, ayr : 1-D float64 arrays (nblocks,), arcsec
    brad, bspread, bmfix : 1-D float64 arrays (nblocks,), arcsec
        ``bmfix``: the block's largest ``|mean_j D_j|`` (mean fixed-deflection offset of a
        pixel's sub-pixels from its centre).
    bc2 : 1-D float64 array (nblocks,), arcsec^2
        The block's largest ``mean_j |D_j|^2``.
    btol : 1-D float64 array (nblocks,), e-/s per pixel
        Smallest tolerance of the block's pixels.
    blk_m1, blk_m2, blk_e : 1-D float64 arrays (nblocks,)
        Bounds on each block (D_ls/D_s = 1) of the free Hessian's norm, of the free deflection's
        second derivatives (1/arcsec) and of its interpolation error (arcsec).
    h : float, arcsec
        Node spacing.
    q2, q4 : float, arcsec^2 and arcsec^4
        ``mean |delta_j|^2`` and ``mean |delta_j|^4`` of the sub-pixel offsets.
    dlsds : 1-D float64 array (nsrc,)
    x0, y0, cos_p, sin_p, inv_q : 1-D float64 arrays (nsrc,)
        Source centres (arcsec), position angle, 1/q.
    rcore : float, arcsec
    rmax, table, gsup, hsup, rtrunc : radial tables of the sources (``SersicPack.radial_tables``
        and ``curvature_table``)
    area : float, arcsec^2
    bstate : 1-D uint8 array (nblocks,) (written)
    bbound : 1-D float64 array (nblocks,), e-/s per pixel (written)
    bval : 2-D float64 array (nsrc, nblocks), e-/s per pixel (written)
        Each source's pixel value in constant blocks (0 elsewhere).
    """
    bmask = np.empty(bx.size, dtype=np.int64)
    _classify_kernel(bx, by, axr, ayr, brad, bspread, bmfix, bc2, btol, blk_m1, blk_m2, blk_e, h,
                     q2, q4, dlsds, x0, y0, cos_p, sin_p, inv_q, rcore, rmax, table, gsup, hsup,
                     rtrunc, area, bstate, bbound, bval, bmask, False)


@jit
def classify_tiles(bx, by, axr, ayr, brad, bspread, bmfix, bc2, btol, blk_m1, blk_m2, blk_e, h,
                   q2, q4, dlsds, x0, y0, cos_p, sin_p, inv_q, rcore, rmax, table, gsup, hsup,
                   rtrunc, area, bstate, bbound, bval, bmask):
    """:func:`classify_blocks` with the sources that a passed block takes as constant.

    In a passed block a source k may be taken as constant, ``bval[k]`` (the middle of its range
    over the disc ``rho0``, as in a constant block, with half the range ``area (up_k - low_k)/2``
    as its share of the bound) instead of being evaluated at the pixel centres (share ``v_k``):
    every source whose half range is at most ``v_k`` is, then the others in source order while
    the bound stays within ``btol``. ``bmask[b]`` has bit k set where source k is evaluated
    (all bits for the other states); ``bbound`` is the bound of the choice made.

    Parameters
    ----------
    bx ... bval
        As :func:`classify_blocks`.
    bmask : 1-D int64 array (nblocks,) (written)
    """
    _classify_kernel(bx, by, axr, ayr, brad, bspread, bmfix, bc2, btol, blk_m1, blk_m2, blk_e, h,
                     q2, q4, dlsds, x0, y0, cos_p, sin_p, inv_q, rcore, rmax, table, gsup, hsup,
                     rtrunc, area, bstate, bbound, bval, bmask, True)


@pjit
def _classify_kernel(bx, by, axr, ayr, brad, bspread, bmfix, bc2, btol, blk_m1, blk_m2, blk_e, h,
                     q2, q4, dlsds, x0, y0, cos_p, sin_p, inv_q, rcore, rmax, table, gsup, hsup,
                     rtrunc, area, bstate, bbound, bval, bmask, per_source):
    """The loop of :func:`classify_blocks` and :func:`classify_tiles` (``per_source``), in
    chunks of blocks (scratch per chunk)."""
    nsrc = x0.size
    ntab = table.shape[1] - 1
    sq2 = math.sqrt(q2)
    sq4 = math.sqrt(q4)
    # sources as bits of an int64: past 62 sources every source is evaluated
    full = np.int64(-1) if nsrc > 62 else (np.int64(1) << nsrc) - 1
    nb = bx.size
    nch = (nb + 255) // 256
    for ch in prange(nch):
        vk = np.empty(nsrc)
        hk = np.empty(nsrc)
        for bi in range(ch * 256, min(nb, (ch + 1) * 256)):
            m1 = blk_m1[bi]
            m2 = blk_m2[bi]
            e = blk_e[bi]
            tx = bx[bi]
            ty = by[bi]
            vmax = 0.0
            vsum = 0.0
            vhalf = 0.0
            for k in range(nsrc):
                vk[k] = 0.0
                hk[k] = 0.0
                f = dlsds[k]
                md = 1.0 + f * m1
                rho0 = brad[bi] * md + f * bspread[bi]
                rt = rtrunc[k]
                rho = rho0 + f * e
                rc, rlo, rhi = _radius_range(tx, ty, f, axr[bi], ayr[bi], x0[k], y0[k], cos_p[k],
                                             sin_p[k], inv_q[k], rho)
                rlo0 = max(0.0, rc - rho0 * inv_q[k])
                bval[k, bi] = 0.0
                if rlo0 < rt:
                    up0, low0, _g, _h = _bracket(rlo0, rc + rho0 * inv_q[k], rmax[k], rt, ntab,
                                                 table, gsup, hsup, k)
                    vmax += up0
                    vhalf += 0.5 * (up0 - low0)
                    hk[k] = 0.5 * (up0 - low0)
                    bval[k, bi] = area * 0.5 * (up0 + low0)
                if rlo >= rt:
                    continue
                up, low, gs, hs = _bracket(rlo, rhi, rmax[k], rt, ntab, table, gsup, hsup, k)
                v = up - low
                smooth = (rhi < rcore) or (rlo > rcore and rhi < rt)
                if smooth and hs < math.inf:
                    g = gs * inv_q[k]
                    ld = md * sq2 + f * math.sqrt(bc2[bi]) + f * m2 * (h * 0.7071067811865476 * sq2
                                                                       + 0.5 * sq4)
                    v2 = g * f * (e + bmfix[bi] + 0.5 * m2 * q2) \
                        + 0.5 * hs * inv_q[k] * inv_q[k] * ld * ld
                    v = min(v, v2)
                vk[k] = v
                vsum += v
            ve = area * vmax * (1.0 + 1e-9)
            vb = area * vsum * (1.0 + 1e-9)
            vc = area * vhalf * (1.0 + 1e-9)
            bmask[bi] = full
            if ve <= btol[bi]:
                bstate[bi] = EMPTY
                bbound[bi] = ve
                for k in range(nsrc):
                    bval[k, bi] = 0.0
            elif vc <= btol[bi]:
                bstate[bi] = CONSTANT
                bbound[bi] = vc
            elif vb <= btol[bi] and (nsrc > 62 or not per_source):
                bstate[bi] = PASSED
                bbound[bi] = vb
            elif vb <= btol[bi]:
                bstate[bi] = PASSED
                # the sources taken as constant: those whose half range is within their share,
                # then the others in order while the bound holds
                mask = full
                tot = 0.0
                for k in range(nsrc):
                    if hk[k] <= vk[k]:
                        mask &= ~(np.int64(1) << k)
                        tot += hk[k]
                    else:
                        tot += vk[k]
                for k in range(nsrc):
                    if (mask >> k) & 1:
                        t2 = tot - vk[k] + hk[k]
                        if area * t2 * (1.0 + 1e-9) <= btol[bi]:
                            mask &= ~(np.int64(1) << k)
                            tot = t2
                bmask[bi] = mask
                bbound[bi] = area * tot * (1.0 + 1e-9)
                for k in range(nsrc):
                    if (mask >> k) & 1:
                        bval[k, bi] = 0.0
            else:
                bstate[bi] = PER_PIXEL
                bbound[bi] = math.inf


@jit
def mark_nodes(blist, rect, nnx, mask):
    """``mask[i, j] = 1`` for the nodes that the blocks ``blist`` interpolate from.

    Parameters
    ----------
    blist : 1-D int64 array
        Blocks.
    rect : 2-D int64 array (nblocks, 4)
        First and last node column, first and last node row of each block's stencils.
    nnx : int
        Node columns.
    mask : 1-D uint8 array (node rows * nnx,) (written where marked; zero it before)
    """
    for t in range(blist.size):
        b = blist[t]
        for i in range(rect[b, 2], rect[b, 3] + 1):
            for j in range(rect[b, 0], rect[b, 1] + 1):
                mask[i * nnx + j] = 1


@jit
def mark_fine(pix, nx, nxf, need):
    """``need[(i + a) nxf + j + b] = True`` for a, b in 0..4 and each pixel ``pix = i nx + j``:
    the 5 x 5 nodes of the fine grid (one node per pixel, node (0, 0) two pixels before pixel
    (0, 0)) that the bicubic stencils of the pixel's sub-pixels read.

    Parameters
    ----------
    pix : 1-D int64 array
    nx, nxf : int
        Pixels and fine nodes along x.
    need : 1-D bool array (fine nodes) (written where marked)
    """
    for t in range(pix.size):
        i = pix[t] // nx
        j = pix[t] - i * nx
        for a in range(5):
            r = (i + a) * nxf + j
            for b in range(5):
                need[r + b] = True


@pjit_fma
def render_blocks(bstate, bbound, bexact, nx, ny, bsize, nbx, xc0, yc0, ps, cax0, cay0, axc, ayc,
                  gx, gy, gx0, gy0, h, hxx, hxy, hyy, spread, mfix, sxx, sxy, syy, c2, dmax, q2, q4,
                  blk_m2, blk_e, blk_es, sub_x, sub_y, sub_ax0, sub_ay0, nsub, dlsds, x0, y0, cos_p, sin_p,
                  inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, rcore, rmax, table, gsup,
                  hsup, rtrunc, jump, tol, area, out, busy, bound, split, bval, ne, ne_start,
                  bmask):
    """Render the pixels of the non-empty blocks (module docstring), row by row.

    Pixel p has centre theta_c and sub-pixels ``theta_j = theta_c + delta_j``; the exact
    sub-pixel positions in the plane of source k (distance ratio f) are
    ``beta_j = theta_j - f (alpha_fix(theta_j) + alpha_free(theta_j))``; the computed centre is
    ``b_c = theta_c - f (axc, ayc)[p]``, whose free part has error at most ``E = blk_e`` (0 when
    exact). The fixed part is cached at every sub-pixel, so ``D_j = alpha_fix(theta_j) -
    alpha_fix(theta_c)`` is known exactly. The free part: ``alpha_free(theta_j) -
    alpha_free(theta_c) = J delta_j + r_j`` with ``|r_j| <= M2 |delta_j|^2 / 2`` (M2: bound of
    the free deflection's second derivatives on the pixel's block) and ``J`` the free Hessian at
    theta_c, within ``eJ = M2 d_n`` of ``J_n``, its value at the nearest node (distance d_n). So
    ``d_j = beta_j - beta_c = w_j - f (J - J_n) delta_j - f r_j`` with
    ``w_j = K delta_j - f D_j``, ``K = 1 - f J_n``, and by Minkowski's inequality

    ``sqrt(mean_j |d_j|^2) <= sqrt(W) + f eJ sqrt(q2) + f M2 sqrt(q4) / 2``,
    ``W = mean_j |w_j|^2 = q2/2 ||K||_F^2 - 2 f (K11 sxx + K12 sxy + K22 syy) + f^2 c2``

    (the sub-pixel grid has ``mean delta delta^T = q2/2``; ``sxx = mean D_x delta_x``,
    ``sxy = mean (D_x delta_y + D_y delta_x)``, ``syy = mean D_y delta_y``,
    ``c2 = mean |D_j|^2``, ``q2 = mean |delta_j|^2``, ``q4 = mean |delta_j|^4``), and
    ``max_j |d_j| <= (||K||_2 + f eJ) dmax + f spread + f M2 dmax^2 / 2``.

    * every ``beta_j`` and the exact centre lie in the disc of radius ``rho = max_j |d_j| +
      2 f E`` about ``b_c``; over it the elliptical radius R lies in ``R(b_c) -+ rho/q``, where
      the (monotone) profile lies in ``[low, up]``: ``|mean_j I(beta_j) - I(b_c)| <= up - low``
      (first order);
    * where the profile is C^2 on the disc (it does not cross the core radius nor the
      truncation), Taylor's formula about the exact centre with ``sum_j delta_j = 0`` gives
      ``|mean_j I(beta_j) - I(b_c)| <= G f (E + mfix + M2 q2/2) + Hs/2 mean_j |d_j|^2``
      with ``G >= sup |grad I|`` (``gsup/q``), ``Hs >= sup ||Hess I||`` (``hsup/q^2``) and
      ``mfix = |mean_j D_j|`` (second order).

    The smaller of the two, summed over the sources and times the pixel area, bounds the centre
    sample's error. Where it is at most ``tol[p]``: ``out[p] = area sum_k I_k(b_c)``. Otherwise
    the error of sampling the pixel ``s x s`` with the interpolated free deflection is at most
    ``area sum_k (f E G + jump_k [disc reaches R_t])`` (the profile is Lipschitz with constant G
    on the disc, up to the truncation's jump): where that is at most ``tol[p]`` (and the block's
    free deflection is interpolated) the pixel is sampled so here (``busy[p] = 2``); else
    ``busy[p] = 1``,
    ``out[p] = 0``, and the caller samples it with the exact deflection. ``bound[p]`` is the
    bound of what was done.

    Parameters
    ----------
    bstate, bbound : 1-D arrays (nblocks,)
        From :func:`classify_blocks`.
    bexact : 1-D uint8 array (nblocks,)
        Blocks whose centre deflections ``(axc, ayc)`` the caller computed exactly (their free
        deflection is not interpolated).
    nx, ny : int
        Image shape.
    bsize, nbx : int
        Block side (pixels) and blocks along x: pixel (i, j) is in block ``(i // bsize) * nbx +
        j // bsize``.
    xc0, yc0, ps : float, arcsec
        Centre of pixel (0, 0) and pixel size; pixel (i, j) is at ``(xc0 + j ps, yc0 + i ps)``.
    cax0, cay0 : 1-D float64 arrays (npix,), arcsec
        Fixed deflection (D_ls/D_s = 1) at the pixel centres.
    axc, ayc : 1-D float64 arrays (npix,), arcsec
        Total deflection at the pixel centres: read in ``bexact`` blocks, written elsewhere.
    gx, gy : 2-D float64 arrays (nodes), arcsec
        Free deflection at the nodes (only the nodes of :func:`mark_nodes` are read).
    gx0, gy0, h : float, arcsec
        Node (0, 0) and node spacing.
    hxx, hxy, hyy : 2-D float64 arrays (nodes)
        The free Hessian at the nodes (read for state-2 blocks).
    spread, mfix : 1-D float64 arrays (npix,), arcsec
        ``max_j |D_j|`` and ``|mean_j D_j|``.
    sxx, sxy, syy, c2 : 1-D float64 arrays (npix,), arcsec^2
    dmax : float, arcsec
        Largest ``|delta_j|``.
    q2, q4 : float, arcsec^2 and arcsec^4
    blk_m2, blk_e : 1-D float64 arrays (nblocks,)
        See :func:`classify_blocks` (``blk_e``: the error of the centres, 0 where exact).
    blk_es : 1-D float64 array (nblocks,), arcsec
        The interpolation error of the free deflection on the node grid, used in the bound of
        the interpolated s x s sampling (``bound[p]`` of the pixels flagged busy: linear in it,
        so the caller can rescale it to a finer grid).
    sub_x, sub_y, sub_ax0, sub_ay0 : 1-D float64 arrays (npix * nsub,), arcsec
        Sub-pixel positions and fixed deflection there, pixel-major.
    nsub : int
        Sub-pixels per pixel.
    dlsds : 1-D float64 array (nsrc,)
    x0 ... cap1 : 1-D float64 arrays (nsrc,)
        The source pack (``curling.kernels.sersic.PACK_FIELDS``).
    rcore : float, arcsec
    rmax, table, gsup, hsup, rtrunc : radial tables of the sources
    jump : 1-D float64 array (nsrc,), e-/s/arcsec^2
        Light at the truncation radius.
    tol : 1-D float64 array (npix,), e-/s per pixel
    area : float, arcsec^2
    out : 2-D float64 array (ngroup, npix), e-/s per pixel (written in the non-empty blocks)
        ``ngroup = 1``: the summed light of the sources; ``split``: one row per source
        (``ngroup = nsrc``), the light of each source alone. The decisions and ``bound`` are the
        same in both modes (the bound of the sum of the rows).
    bound : 1-D float64 array (npix,), e-/s per pixel (written in the non-empty blocks)
    busy : 1-D uint8 array (npix,) (written in the non-empty blocks)
    split : bool
        Write each source's light to its own row of ``out``.
    bval : 2-D float64 array (nsrc, nblocks), e-/s per pixel
        From :func:`classify_blocks`: the pixel values of the constant blocks.
    ne, ne_start : 1-D int64 arrays
        The non-empty blocks, ascending (``ne``), and where each row of blocks starts in it:
        block row r holds ``ne[ne_start[r]:ne_start[r + 1]]`` (``ne_start`` has ``ceil(ny /
        bsize) + 1`` entries). Only their pixels are visited; the arrays of the other pixels are
        neither read nor written.
    bmask : 1-D int64 array (nblocks,)
        From :func:`classify_tiles`: bit k set where source k is evaluated; in passed blocks
        the other sources take their constant value ``bval[k]``.
    """
    ntask = min(ny, NTASK)
    nsrc = x0.size
    ntab = table.shape[1] - 1
    sq2 = math.sqrt(q2)
    sq4 = math.sqrt(q4)
    inv_h = 1.0 / h
    ncol = gx.shape[1]
    ppc = max(1, _CH // nsub)
    side = int(round(math.sqrt(nsub)))
    nbuf = max(nx, ppc * nsub)
    ngroup = out.shape[0]
    for task in prange(ntask):
        u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, _acc = _scratch(nbuf)
        accs = np.empty((ngroup, nbuf))
        tx = np.empty(nbuf)
        ty = np.empty(nbuf)
        ax = np.empty(nbuf)
        ay = np.empty(nbuf)
        colx = np.empty(ncol)
        coly = np.empty(ncol)
        colsx = np.empty((side, ncol))
        colsy = np.empty((side, ncol))
        jl = np.empty(nx, dtype=np.int64)
        pl = np.empty(nx, dtype=np.int64)
        bl = np.empty(nx, dtype=np.int64)
        vs = np.empty(nx)
        bb = np.empty(nx)
        rlo = np.empty(nx)
        rhi = np.empty(nx)
        ld2 = np.empty(nx)
        lin = np.empty(nx)
        ilo = np.empty(nx)
        ihi = np.empty(nx)
        mk = np.empty(nx, dtype=np.int64)
        cx = np.empty(nx)
        cy = np.empty(nx)
        cax = np.empty(nx)
        cay = np.empty(nx)
        ctmp = np.empty(nx)
        for i in range(task, ny, ntask):
            _render_row(i, bstate, bbound, bexact, nx, bsize, nbx, xc0, yc0, ps, cax0, cay0,
                        axc, ayc, gx, gy, gx0, gy0, h, inv_h, ncol, hxx, hxy, hyy, spread, mfix,
                        sxx, sxy, syy, c2, dmax, q2, sq2, sq4, blk_m2, blk_e, blk_es, sub_x, sub_y,
                        sub_ax0, sub_ay0, nsub, ppc, nsrc, ntab, dlsds, x0, y0, cos_p, sin_p,
                        inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, rcore, rmax,
                        table, gsup, hsup, rtrunc, jump, tol, area, out, busy, bound, u, ubits,
                        ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, accs, tx, ty, ax, ay,
                        colx, coly, colsx, colsy, jl, pl, bl, vs, bb, rlo, rhi, ld2, lin, ilo, ihi,
                        split, bval, ne, ne_start, bmask, mk, cx, cy, cax, cay, ctmp)


@jit_fma
def _groups_chunk(n, tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp,
                  u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb,
                  k2bits, k2f, accs, split):
    """The light of the first ``n`` samples into ``accs``: summed over the sources into row 0,
    or (``split``) source k into row k."""
    if not split:
        _sources_chunk(tx[:n], ty[:n], ax[:n], ay[:n], dlsds, x0, y0, cos_p, sin_p, inv_q,
                       inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits,
                       mf, pa, k1bits, k1f, pb, k2bits, k2f, accs[0])
        return
    for k in range(x0.size):
        e = k + 1
        _sources_chunk(tx[:n], ty[:n], ax[:n], ay[:n], dlsds[k:e], x0[k:e], y0[k:e], cos_p[k:e],
                       sin_p[k:e], inv_q[k:e], inv_re2[k:e], c[k:e], b[k:e], amp[k:e],
                       u_trunc[k:e], u_core[k:e], cap0[k:e], cap1[k:e], u, ubits, ebuf, mbits,
                       mf, pa, k1bits, k1f, pb, k2bits, k2f, accs[k])


@jit_fma
def _masked_chunk(n, mk, jl, brow, bsize, area, tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p, inv_q,
                  inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits, mf, pa,
                  k1bits, k1f, pb, k2bits, k2f, accs, split, bval, cx, cy, cax, cay, ctmp):
    """As :func:`_groups_chunk` for the centre samples of one row, source k evaluated only at
    the samples whose mask ``mk`` has bit k (the others take the block's constant value
    ``bval[k] / area``), the sources added in order."""
    ngroup = accs.shape[0]
    for g in range(ngroup):
        for t in range(n):
            accs[g, t] = 0.0
    inv_a = 1.0 / area
    for k in range(x0.size):
        bit = np.int64(1) << k
        m = 0
        for t in range(n):
            if mk[t] & bit:
                cx[m] = tx[t]
                cy[m] = ty[t]
                cax[m] = ax[t]
                cay[m] = ay[t]
                m += 1
        e = k + 1
        if m:
            _sources_chunk(cx[:m], cy[:m], cax[:m], cay[:m], dlsds[k:e], x0[k:e], y0[k:e],
                           cos_p[k:e], sin_p[k:e], inv_q[k:e], inv_re2[k:e], c[k:e], b[k:e],
                           amp[k:e], u_trunc[k:e], u_core[k:e], cap0[k:e], cap1[k:e], u, ubits,
                           ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, ctmp)
        g = k if split else 0
        q = 0
        for t in range(n):
            if mk[t] & bit:
                accs[g, t] += ctmp[q]
                q += 1
            else:
                accs[g, t] += bval[k, brow + jl[t] // bsize] * inv_a


@jit_fma
def _render_row(i, bstate, bbound, bexact, nx, bsize, nbx, xc0, yc0, ps, cax0, cay0, axc, ayc, gx, gy, gx0,
               gy0, h, inv_h, ncol, hxx, hxy, hyy, spread, mfix, sxx, sxy, syy, c2, dmax, q2, sq2,
               sq4, blk_m2, blk_e, blk_es, sub_x, sub_y, sub_ax0, sub_ay0, nsub, ppc, nsrc, ntab, dlsds,
               x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1,
               rcore, rmax, table, gsup, hsup, rtrunc, jump, tol, area, out, busy, bound, u,
               ubits, ebuf, mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, accs, tx, ty, ax, ay,
               colx, coly, colsx, colsy, jl, pl, bl, vs, bb, rlo, rhi, ld2, lin, ilo, ihi, split,
               bval, ne, ne_start, bmask, mk, cx, cy, cax, cay, ctmp):
    """One row of :func:`render_blocks` (scratch arrays from the caller; ``accs`` one row per
    row of ``out``)."""
    ngroup = out.shape[0]
    brow = (i // bsize) * nbx
    yrow = yc0 + i * ps
    # the row's pixels in constant blocks take their values; those of the others (not empty) are
    # listed
    n = 0
    p0 = i * nx
    nsrc_ = x0.size
    br = i // bsize
    for qb in range(ne_start[br], ne_start[br + 1]):
        blk = ne[qb]
        st = bstate[blk]
        jb = (blk - brow) * bsize
        for j in range(jb, min(nx, jb + bsize)):
            if st == CONSTANT:
                if split:
                    for g in range(ngroup):
                        out[g, p0 + j] = bval[g, blk]
                else:
                    tot = 0.0
                    for k in range(nsrc_):
                        tot += bval[k, blk]
                    out[0, p0 + j] = tot
            elif st != EMPTY:
                jl[n] = j
                mk[n] = bmask[blk]
                n += 1
    if n == 0:
        return
    # the free deflection at the row's y, interpolated along each node column
    fy = (yrow - gy0) * inv_h
    iy = math.floor(fy)
    wy0, wy1, wy2, wy3 = _w4(fy - iy)
    r = int(iy) - 1
    for col in range(ncol):
        colx[col] = wy0 * gx[r, col] + wy1 * gx[r + 1, col] + wy2 * gx[r + 2, col] \
            + wy3 * gx[r + 3, col]
        coly[col] = wy0 * gy[r, col] + wy1 * gy[r + 1, col] + wy2 * gy[r + 2, col] \
            + wy3 * gy[r + 3, col]
    for t in range(n):
        j = jl[t]
        p = p0 + j
        x = xc0 + j * ps
        tx[t] = x
        ty[t] = yrow
        if bexact[brow + j // bsize]:
            ax[t] = axc[p]
            ay[t] = ayc[p]
        else:
            fx = (x - gx0) * inv_h
            jx = math.floor(fx)
            wx0, wx1, wx2, wx3 = _w4(fx - jx)
            q = int(jx) - 1
            ax[t] = cax0[p] + (wx0 * colx[q] + wx1 * colx[q + 1] + wx2 * colx[q + 2]
                               + wx3 * colx[q + 3])
            ay[t] = cay0[p] + (wx0 * coly[q] + wx1 * coly[q + 1] + wx2 * coly[q + 2]
                               + wx3 * coly[q + 3])
            axc[p] = ax[t]
            ayc[p] = ay[t]
    full = np.int64(-1) if nsrc > 62 else (np.int64(1) << nsrc) - 1
    partial = False
    for t in range(n):
        if mk[t] != full:
            partial = True
            break
    if partial:
        _masked_chunk(n, mk, jl, brow, bsize, area, tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p,
                      inv_q, inv_re2, c, b, amp, u_trunc, u_core, cap0, cap1, u, ubits, ebuf,
                      mbits, mf, pa, k1bits, k1f, pb, k2bits, k2f, accs, split, bval, cx, cy,
                      cax, cay, ctmp)
    else:
        _groups_chunk(n, tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b,
                      amp, u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits, mf, pa, k1bits,
                      k1f, pb, k2bits, k2f, accs, split)
    # passed blocks take the centre sample; the per-pixel ones are compacted (index t)
    m = 0
    for t in range(n):
        j = jl[t]
        p = p0 + j
        blk = brow + j // bsize
        if bstate[blk] == PASSED:
            for g in range(ngroup):
                out[g, p] = area * accs[g, t]
            bound[p] = bbound[blk]
            busy[p] = 0
        else:
            pl[m] = t
            bl[m] = blk
            m += 1
    if m == 0:
        return
    ni = int(math.floor(fy + 0.5))
    dny = (fy - ni) * h
    for t in range(m):
        vs[t] = 0.0
        bb[t] = 0.0
    for k in range(nsrc):
        irm = 1.0 / rmax[k]
        f = dlsds[k]
        iq = inv_q[k]
        ck = cos_p[k]
        sk = sin_p[k]
        xk = x0[k]
        yk = y0[k]
        # vectorisable: the disc and the second-order pieces
        for t in range(m):
            tt = pl[t]
            p = p0 + jl[tt]
            blk = bl[t]
            m2 = blk_m2[blk]
            e = blk_e[blk]
            fx = (tx[tt] - gx0) * inv_h
            nj = int(math.floor(fx + 0.5))
            dnx = (fx - nj) * h
            ej = m2 * math.sqrt(dnx * dnx + dny * dny)
            k11 = 1.0 - f * hxx[ni, nj]
            k12 = -f * hxy[ni, nj]
            k22 = 1.0 - f * hyy[ni, nj]
            kf2 = k11 * k11 + 2.0 * k12 * k12 + k22 * k22
            w = 0.5 * q2 * kf2 - 2.0 * f * (k11 * sxx[p] + k12 * sxy[p] + k22 * syy[p]) \
                + f * f * c2[p]
            w = max(w, 0.0)
            hd = 0.5 * (k11 - k22)
            k2n = abs(0.5 * (k11 + k22)) + math.sqrt(hd * hd + k12 * k12)
            rem = 0.5 * f * m2
            rho = (k2n + f * ej) * dmax + rem * dmax * dmax + f * (spread[p] + 2.0 * e)
            dx = (tx[tt] - f * ax[tt]) - xk
            dy = (yrow - f * ay[tt]) - yk
            xp = ck * dx + sk * dy
            yp = (ck * dy - sk * dx) * iq
            rc = math.sqrt(xp * xp + yp * yp)
            rr = rho * iq
            lo = max(0.0, rc - rr)
            hi = rc + rr
            rlo[t] = lo
            rhi[t] = hi
            # table nodes R_i = rmax (i/N)^2: one node of margin below, two above
            ilo[t] = min(max(math.floor(ntab * math.sqrt(lo * irm)) - 1.0, 0.0),
                         float(ntab))
            ihi[t] = math.floor(ntab * math.sqrt(hi * irm)) + 2.0
            ld = math.sqrt(w) + f * ej * sq2 + rem * sq4
            ld2[t] = 0.5 * iq * iq * ld * ld
            lin[t] = f * (e + mfix[p] + 0.5 * m2 * q2)
        rt = rtrunc[k]
        jk = jump[k]
        for t in range(m):
            lo = rlo[t]
            if lo >= rt:
                continue
            hi = rhi[t]
            il = int(ilo[t])
            up = table[k, il]
            gs = gsup[k, il]
            hs = hsup[k, il]
            fh = ihi[t]
            low = table[k, int(fh)] if (fh <= ntab and hi < rt) else 0.0
            v = up - low
            g = gs * iq
            smooth = (hi < rcore) or (lo > rcore and hi < rt)
            if smooth and hs < math.inf:
                v = min(v, g * lin[t] + hs * ld2[t])
            vs[t] += v
            bb[t] += f * blk_es[bl[t]] * g + (jk if hi >= rt else 0.0)
    nb2 = 0
    for t in range(m):
        tt = pl[t]
        p = p0 + jl[tt]
        v = area * vs[t] * (1.0 + 1e-9)
        w = area * bb[t] * (1.0 + 1e-9)
        if v <= tol[p]:
            for g in range(ngroup):
                out[g, p] = area * accs[g, tt]
            bound[p] = v
            busy[p] = 0
        elif (not bexact[bl[t]]) and w <= tol[p]:
            bound[p] = w
            busy[p] = 2
            pl[nb2] = p
            nb2 += 1
        else:
            for g in range(ngroup):
                out[g, p] = 0.0
            bound[p] = w
            busy[p] = 1
    if nb2 == 0:
        return
    # the s x s sampling of the pixels marked 2, ppc pixels at a time; the free deflection
    # interpolated separably (each sub-row's node columns first, as at the centres)
    side = colsx.shape[0]
    for a in range(side):
        sy = sub_y[pl[0] * nsub + a * side]
        fy = (sy - gy0) * inv_h
        iy = math.floor(fy)
        wy0, wy1, wy2, wy3 = _w4(fy - iy)
        r = int(iy) - 1
        for col in range(ncol):
            colsx[a, col] = wy0 * gx[r, col] + wy1 * gx[r + 1, col] + wy2 * gx[r + 2, col] \
                + wy3 * gx[r + 3, col]
            colsy[a, col] = wy0 * gy[r, col] + wy1 * gy[r + 1, col] + wy2 * gy[r + 2, col] \
                + wy3 * gy[r + 3, col]
    scale = area / nsub
    for g0 in range(0, nb2, ppc):
        g1 = min(nb2, g0 + ppc)
        ms = (g1 - g0) * nsub
        for t in range(g0, g1):
            p = pl[t]
            for jj in range(nsub):
                s = p * nsub + jj
                rr_ = (t - g0) * nsub + jj
                a = jj // side
                x = sub_x[s]
                fx = (x - gx0) * inv_h
                jx = math.floor(fx)
                wx0, wx1, wx2, wx3 = _w4(fx - jx)
                q = int(jx) - 1
                tx[rr_] = x
                ty[rr_] = sub_y[s]
                ax[rr_] = sub_ax0[s] + (wx0 * colsx[a, q] + wx1 * colsx[a, q + 1]
                                        + wx2 * colsx[a, q + 2] + wx3 * colsx[a, q + 3])
                ay[rr_] = sub_ay0[s] + (wx0 * colsy[a, q] + wx1 * colsy[a, q + 1]
                                        + wx2 * colsy[a, q + 2] + wx3 * colsy[a, q + 3])
        _groups_chunk(ms, tx, ty, ax, ay, dlsds, x0, y0, cos_p, sin_p, inv_q, inv_re2, c, b,
                      amp, u_trunc, u_core, cap0, cap1, u, ubits, ebuf, mbits, mf, pa, k1bits,
                      k1f, pb, k2bits, k2f, accs, split)
        for g in range(ngroup):
            for t in range(g0, g1):
                tot = 0.0
                for jj in range((t - g0) * nsub, (t - g0 + 1) * nsub):
                    tot += accs[g, jj]
                out[g, pl[t]] = scale * tot
