"""The proven fast render of the pixelated likelihood (docs/likelihoods.md, "Speed and exactness").

:class:`FastRender` holds what a :class:`~curling.likelihoods.pixelated.Pixelated` caches once
(the fixed components at the pixel centres and sub-pixels, the per-pixel spreads of the fixed
deflection over the sub-pixels, the node grid, the blocks on which the free deflection is bounded,
the tiles that are classified, the profile tables) and produces, per call, the model image with an
a-priori bound per pixel of its difference to the full ``s x s`` sampling:

1. proven bounds of the free dPIEs' derivatives on blocks of ``block x block`` pixels
   (:mod:`curling.kernels.dpie_bounds`): the Lipschitz constant and second derivatives of the
   free deflection, and its bicubic interpolation error from the fourth derivatives;
2. one exact ray per tile of ``tile x tile`` pixels and the tile's state
   (:func:`curling.kernels.fast_render.classify_blocks`): empty (no light above ``tau
   sigma_pix`` can reach it: its pixels are 0), passed (every pixel may take its centre sample)
   or bounded pixel by pixel;
3. the free deflection exactly at the nodes (every ``interp_step`` pixels) that the non-empty
   tiles read, interpolated (bicubic) to their pixel centres; one pass over those pixels
   (:func:`curling.kernels.fast_render.render_blocks`): the centre sample where it is provably
   within ``tau sigma_pix`` of the ``s x s`` mean, else the ``s x s`` sampling with the
   interpolated free deflection where that is within ``tau sigma_pix``, else (step 4) with the
   exact one;
4. the remaining pixels sampled ``s x s`` with the exact free deflection.

Empty tiles cost one ray and a table look-up per source, so the cost follows the lensed light.
"""
from __future__ import annotations

import math

import numpy as np

from ..data.pixels import pixel_centers
from ..kernels import dpie_bounds as _db
from ..kernels import interp as _ki
from ..kernels import sersic_tables as _kt
from ..kernels.fast_render import (
    CONSTANT,
    PASSED,
    PER_PIXEL,
    classify_blocks,
    mark_fine,
    mark_nodes,
    render_blocks,
)
from ..mass.profiles import add_deflection, add_hessian

__all__ = ["FastRender", "curvature_table", "source_tables"]

#: proven-bound forms of the block boxes: direct enclosure of M1 and of the second derivatives of
#: alpha, direct enclosure of its fourth derivatives
_FORMS = _db.FORMS_DIRECT | _db.FORMS_FIFTH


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


class FastRender:
    """The cached part and the per-call steps of the proven fast render (module docstring).

    Parameters
    ----------
    lk : Pixelated
        The likelihood (its image, pack, tables and tolerance).
    context : ModelContext
    cache : PointCache
        The fixed part at every sub-pixel (pixel-major).
    """

    def __init__(self, lk, context, cache):
        img = lk.image
        ny, nx = img.shape
        ps = img.pixel_scale
        s = lk.subsample
        nsub = s * s
        self.shape = (ny, nx)
        self.ps = ps
        self.s = s
        xc, yc = pixel_centers(img.shape, ps, img.center)
        self.xc0, self.yc0 = float(xc[0]), float(yc[0])
        X, Y = np.meshgrid(xc, yc)
        self.centres = context.fast.at(X.ravel(), Y.ravel())
        #: the fixed part at every sub-pixel
        self._cc = cache
        c = self.centres
        dax = cache.ax0.reshape(-1, nsub) - c.ax0[:, None]
        day = cache.ay0.reshape(-1, nsub) - c.ay0[:, None]
        sj = np.sqrt(dax ** 2 + day ** 2)
        off = ((np.arange(s) + 0.5) / s - 0.5) * ps
        DY, DX = np.meshgrid(off, off, indexing="ij")  # sub-pixel (a, b): a along y, b along x
        DX = DX.ravel()[None, :]
        DY = DY.ravel()[None, :]
        d2 = (DX * DX + DY * DY).ravel()
        self.spread = np.ascontiguousarray(sj.max(axis=1))
        self.mfix = np.ascontiguousarray(np.sqrt(dax.mean(axis=1) ** 2 + day.mean(axis=1) ** 2))
        self.sxx = np.ascontiguousarray((dax * DX).mean(axis=1))
        self.sxy = np.ascontiguousarray((dax * DY + day * DX).mean(axis=1))
        self.syy = np.ascontiguousarray((day * DY).mean(axis=1))
        self.c2 = np.ascontiguousarray((sj * sj).mean(axis=1))
        self.dmax = float(np.sqrt(d2.max()))
        self.q2 = float(d2.mean())
        self.q4 = float((d2 * d2).mean())
        self.offsets = np.arange(nsub)
        # node grid of the free deflection: node (0, 0) two steps before the first pixel centre,
        # one step beyond the sub-pixels' reach plus the stencil's two
        h = lk.interp_step * ps
        self.h = h
        self.gx0 = float(xc[0]) - 2.0 * h
        self.gy0 = float(yc[0]) - 2.0 * h
        nnx = int(math.ceil((xc[-1] + 0.5 * ps - self.gx0) / h)) + 3
        nny = int(math.ceil((yc[-1] + 0.5 * ps - self.gy0) / h)) + 3
        gx, gy = np.meshgrid(self.gx0 + h * np.arange(nnx), self.gy0 + h * np.arange(nny))
        self.nodes = (np.ascontiguousarray(gx.ravel()), np.ascontiguousarray(gy.ravel()),
                      (nny, nnx))
        # blocks of B x B pixels; their boxes hold the pixels and the stencils of their points
        B = lk.block
        self.block = B
        j0, j1 = _cells(nx, B)
        i0, i1 = _cells(ny, B)
        self.nbx = j0.size
        pad = 0.5 * ps + 2.0 * h
        XL, YL = np.meshgrid(xc[j0] - pad, yc[i0] - pad)
        XH, YH = np.meshgrid(xc[j1] + pad, yc[i1] + pad)
        self.boxes = tuple(np.ascontiguousarray(a.ravel()) for a in (XL, XH, YL, YH))
        self.nblocks = self.boxes[0].size
        BI, BJ = np.meshgrid(np.arange(ny) // B, np.arange(nx) // B, indexing="ij")
        #: block of each pixel
        self.blkid = np.ascontiguousarray((BI * self.nbx + BJ).ravel())
        noise = lk._noise
        tau = lk.tolerance
        if img.psf is None:
            tol = np.where(lk._used, tau * noise, np.inf)
        else:
            # a convolved pixel's error is at most sum |psf| times the largest error it sees
            tol = np.full(noise.size, tau * float(noise[lk._used].min())
                          / float(np.abs(img.psf).sum()))
        self.tol = np.ascontiguousarray(tol)
        self.hsup = curvature_table(lk.pack, lk._tables[0], lk._tables[1].shape[1] - 1)
        self._make_tiles(lk, c, cache, xc, yc, nnx, nny)
        self._zero_nodes = np.zeros((nny, nnx))
        #: the fine node grid (one node per pixel, two before the first pixel centre): origin
        #: (arcsec) and shape
        self.fine = (float(xc[0]) - 2.0 * ps, float(yc[0]) - 2.0 * ps, (ny + 6, nx + 6))
        self.last_n_fine = None
        self._zero_pix = np.zeros(nx * ny)
        self.last_n_empty_tiles = self.last_n_pass_tiles = self.last_n_tiles = None
        #: free-deflection evaluations at nodes (deflection and Hessian) in the last call
        self.last_n_nodes = None
        self._memo = None

    def _make_tiles(self, lk, c, cache, xc, yc, nnx, nny):
        """The tiles of ``T x T`` pixels (T divides the block side) that the render classifies:
        their reference pixels (the middle one), the tile maxima of the pixel quantities, the
        block of each tile and the node rectangle that each tile's stencils read."""
        ny, nx = self.shape
        ps, h, nsub = self.ps, self.h, self.s * self.s
        B = self.block
        T = math.gcd(int(lk.tile), B)
        self.tile = T
        j0, j1 = _cells(nx, T)
        i0, i1 = _cells(ny, T)
        self.ntx = j0.size
        nty = i0.size
        TI, TJ = np.meshgrid(np.arange(ny) // T, np.arange(nx) // T, indexing="ij")
        #: tile of each pixel
        self.tileid = np.ascontiguousarray((TI * self.ntx + TJ).ravel())
        self._tile_order = np.argsort(self.tileid, kind="stable")
        self._tile_start = np.searchsorted(self.tileid[self._tile_order],
                                           np.arange(self.ntx * ((ny + T - 1) // T) + 1))
        nt = self.ntx * nty
        self.ntiles = nt
        BI, BJ = np.meshgrid(i0 // B, j0 // B, indexing="ij")
        #: block of each tile
        self.tile_blk = np.ascontiguousarray((BI * self.nbx + BJ).ravel())
        RI, RJ = np.meshgrid(np.minimum(i0 + T // 2, ny - 1), np.minimum(j0 + T // 2, nx - 1),
                             indexing="ij")
        self.tpix = np.ascontiguousarray((RI * nx + RJ).ravel())
        self.tx = np.ascontiguousarray(c.x[self.tpix])
        self.ty = np.ascontiguousarray(c.y[self.tpix])
        t_sub = np.repeat(self.tileid, nsub)
        ref = self.tpix[t_sub]
        rad = np.hypot(cache.x - c.x[ref], cache.y - c.y[ref])
        spr = np.hypot(cache.ax0 - c.ax0[ref], cache.ay0 - c.ay0[ref])

        def tmax(v, at):
            out = np.zeros(nt)
            np.maximum.at(out, at, v)
            return np.ascontiguousarray(out)

        self.trad = tmax(rad, t_sub)
        self.tspread = tmax(spr, t_sub)
        self.tmfix = tmax(self.mfix, self.tileid)
        self.tc2 = tmax(self.c2, self.tileid)
        tt = np.full(nt, np.inf)
        np.minimum.at(tt, self.tileid, self.tol)
        self.ttol = np.ascontiguousarray(tt)
        pad_s = 0.5 * ps
        cj0 = np.floor((xc[j0] - pad_s - self.gx0) / h).astype(np.int64) - 2
        cj1 = np.floor((xc[j1] + pad_s - self.gx0) / h).astype(np.int64) + 3
        ci0 = np.floor((yc[i0] - pad_s - self.gy0) / h).astype(np.int64) - 2
        ci1 = np.floor((yc[i1] + pad_s - self.gy0) / h).astype(np.int64) + 3
        CJ0, CI0 = np.meshgrid(np.clip(cj0, 0, nnx - 1), np.clip(ci0, 0, nny - 1))
        CJ1, CI1 = np.meshgrid(np.clip(cj1, 0, nnx - 1), np.clip(ci1, 0, nny - 1))
        #: first and last node column and row that each tile reads
        self.node_rect = np.ascontiguousarray(
            np.stack([CJ0.ravel(), CJ1.ravel(), CI0.ravel(), CI1.ravel()], axis=1))

    # -- per call --------------------------------------------------------------------------
    def _block_bounds(self, rows):
        """Per block (D_ls/D_s = 1): M2 and the fourth derivatives of the free dPIEs."""
        nb = self.nblocks
        m1 = np.zeros(nb)
        b = np.zeros((nb, 8))
        tmp = np.empty((nb, _db.NOUT))
        xl, xh, yl, yh = self.boxes
        for m in range(rows[0].size):
            _db.bounds_boxes_dpie(rows[0][m], rows[1][m], rows[2][m], rows[3][m], rows[4][m],
                                  rows[5][m], rows[6][m], rows[7][m], xl, xh, yl, yh, _FORMS,
                                  math.inf, 1, tmp)
            m1 += tmp[:, 0]
            b += tmp[:, 1:9]
        # |D^2 ax[u, u]| <= max(|phi_XXX|, |phi_XYY|) + |phi_XXY|, and for ay
        bx = np.maximum(b[:, 0], b[:, 1]) + b[:, 2]
        by = np.maximum(b[:, 2], b[:, 3]) + b[:, 1]
        m2 = np.sqrt(bx * bx + by * by)
        return m1, m2, b[:, 4:8]

    def _lens_part(self, lk, rows, packs, free):
        """What depends on the lens alone (kept while the free dPIE rows do not change, e.g.
        across the sources of one call): the block bounds gathered to the tiles, the blocks whose
        interpolation error is too large, the exact rays at the tiles' reference pixels; the node
        values are kept in the same memo (:meth:`_free_nodes`)."""
        key = tuple(np.asarray(r).tobytes() for r in rows)
        if self._memo is not None and self._memo["key"] == key:
            return self._memo["part"]
        c = self.centres
        nb, nt, tb = self.nblocks, self.ntiles, self.tile_blk
        axr = c.ax0[self.tpix].copy()
        ayr = c.ay0[self.tpix].copy()
        bad = np.zeros(nb, dtype=bool)
        err_f = err_s = np.zeros(nt)
        if free:
            m1, m2, d4 = self._block_bounds(rows)
            add_deflection(packs, self.tx, self.ty, axr, ayr)
            if lk.interpolate:
                h4 = 3.0 / 128.0 * self.h ** 4
                ex = h4 * (d4[:, 0] + 1.25 * d4[:, 1])
                ey = h4 * (d4[:, 2] + 1.25 * d4[:, 3])
                # + the rounding of the node values (a few ulps, times the weights' sum <= 25/16)
                rnd = 1e-14 * float(np.abs(axr - c.ax0[self.tpix]).max()
                                    + np.abs(ayr - c.ay0[self.tpix]).max() + 1.0)
                err = np.sqrt(ex * ex + ey * ey) * (1.0 + 1e-9) + rnd
                # the same bound on the fine grid (one node per pixel)
                err_fb = (np.sqrt(ex * ex + ey * ey) * (self.ps / self.h) ** 4 * (1.0 + 1e-9)
                          + rnd)
                err_f = err_fb[tb]
                # blocks whose proven error is too large: the exact free deflection at their centres
                bad = err > lk.interp_max_error
                err_s = err[tb]
                # their centres are exact; the fine grid's error stands for it in the discs, which
                # then hold the fine-interpolated sub-pixel rays too
                err = np.where(bad, err_fb, err)
            else:
                bad[:] = True
                err = np.zeros(nb)
            m1, m2, err = (np.ascontiguousarray(v[tb]) for v in (m1, m2, err))
        else:
            m1 = m2 = err = np.zeros(nt)
        part = (m1, m2, err, bad, axr, ayr)
        nn = self.nodes[0].size
        nf = self.fine[2][0] * self.fine[2][1]
        self._memo = {"key": key, "part": part, "err_f": err_f, "err_s": err_s,
                      "nodes": {False: [np.zeros(nn) for _ in range(2)],
                                True: [np.zeros(nn) for _ in range(3)]},
                      "done": {False: np.zeros(nn, dtype=bool), True: np.zeros(nn, dtype=bool)},
                      "fine": [np.zeros(nf), np.zeros(nf)], "fine_done": np.zeros(nf, dtype=bool)}
        return part

    def image(self, lk, packs, dls, source=None, pack=None, tables=None, tol_scale=1.0,
              split=None):
        """Model image (flat, e-/s per pixel) and its bound per pixel.

        Parameters
        ----------
        lk : Pixelated
        packs : mapping
            The free lens components (``state.packs``).
        dls : 1-D array (nsrc,)
            D_ls/D_s of each source.
        source : int, optional
            Only that source (an index), else all of them.
        pack : SersicPack, optional
            Render this pack instead of the likelihood's own (free source shapes), with its
            ``tables``: a single-source pack with ``source``, else one entry per source.
        tables : tuple, optional
            ``(rmax, table, gsup, rtrunc, hsup, jump)`` of ``pack`` (:func:`source_tables`).
        tol_scale : float
            Multiplies every pixel's tolerance (e.g. ``1 / flux`` for a unit-flux render).
        split : list of SersicPack, optional
            The single-source packs of ``pack`` (scaled like it): return each one's image (2-D,
            one row per source) instead of their sum; the decisions, and so the bound (of the
            sum of the rows), are those of the summed render.

        Returns
        -------
        image : 1-D array (npix,), or 2-D (nsrc, npix) with ``split``; e-/s per pixel
        bound : 1-D array (npix,), e-/s per pixel
        """
        rows = packs.get("dpie") if packs else None
        if rows is None:
            rows = (np.zeros(0),) * 8
        c = self.centres
        ny, nx = self.shape
        npix = nx * ny
        p = lk.pack
        rmax, table, gsup, rtrunc = lk._tables
        hsup, jump = self.hsup, lk._jump
        if source is not None:
            k = int(source)
            sl = slice(k, k + 1)
            dls = np.ascontiguousarray(dls[sl])
            if pack is None:
                p = lk._subpacks[k]
                rmax, table, gsup, rtrunc = rmax[sl], table[sl], gsup[sl], rtrunc[sl]
                hsup, jump = hsup[sl], jump[sl]
        if pack is not None:
            p = pack
            rmax, table, gsup, rtrunc, hsup, jump = tables
        ngroup = len(split) if split else 1
        if ngroup != 1 and ngroup != len(p):
            raise ValueError(f"fast render: split has {ngroup} packs for {len(p)} sources")
        tol, ttol = self.tol, self.ttol
        if tol_scale != 1.0:
            tol, ttol = tol * tol_scale, ttol * tol_scale
        free = rows[0].size > 0
        nt = self.ntiles
        m1, m2, err, bad, axr, ayr = self._lens_part(lk, rows, packs, free)
        tbad = bad[self.tile_blk]
        state = np.empty(nt, dtype=np.uint8)
        tbound = np.empty(nt)
        tval = np.empty((len(p), nt))
        classify_blocks(self.tx, self.ty, axr, ayr, self.trad, self.tspread, self.tmfix, self.tc2,
                        ttol, m1, m2, err, self.h, self.q2, self.q4, dls, p.x0, p.y0, p.cos_p,
                        p.sin_p, p.inv_q, float(p.core), rmax, table, gsup, hsup, rtrunc,
                        self.ps * self.ps, state, tbound, tval)
        # the tiles whose pixels are computed (neither empty nor constant)
        live = (state == PASSED) | (state == PER_PIXEL)
        tlist = np.flatnonzero(live)
        nconst = int(np.count_nonzero(state == CONSTANT))
        self.last_n_const_tiles = nconst
        self.last_n_empty_tiles = int(nt - tlist.size - nconst)
        self.last_n_pass_tiles = int((state == PASSED).sum())
        self.last_interp_error = float(err[live].max()) if tlist.size else 0.0
        self.last_n_nodes = 0
        out = np.zeros((ngroup, npix))
        bound = np.ascontiguousarray(tbound[self.tileid])
        busy = np.zeros(npix, dtype=np.uint8)
        gx = gy = hxx = hxy = hyy = self._zero_nodes
        axc = ayc = self._zero_pix
        texact = np.zeros(nt, dtype=np.uint8)
        if tlist.size and free:
            ilist = tlist[~tbad[tlist]]
            if ilist.size:
                gx, gy = self._free_nodes(packs, ilist, hessian=False)
            plist = tlist[state[tlist] == PER_PIXEL]
            if plist.size:
                hxx, hxy, hyy = self._free_nodes(packs, plist, hessian=True)
            xlist = tlist[tbad[tlist]]
            axc = np.empty(npix)
            ayc = np.empty(npix)
            if xlist.size:
                pix = self.tile_pixels(xlist)
                fx, fy = c.ax0[pix].copy(), c.ay0[pix].copy()
                add_deflection(packs, c.x[pix], c.y[pix], fx, fy)
                axc[pix] = fx
                ayc[pix] = fy
                texact[xlist] = 1
        elif tlist.size:
            # no free deflection: the centres are the fixed part, exactly
            axc, ayc = c.ax0.copy(), c.ay0.copy()
            texact[:] = 1
        cc = lk._cache
        if tlist.size or nconst:
            render_blocks(state, tbound, texact, nx, ny, self.tile, self.ntx, self.xc0,
                          self.yc0, self.ps, c.ax0, c.ay0, axc, ayc, gx, gy, self.gx0, self.gy0,
                          self.h, hxx, hxy, hyy, self.spread, self.mfix, self.sxx, self.sxy,
                          self.syy, self.c2, self.dmax, self.q2, self.q4, m2, err,
                          np.ascontiguousarray(self._memo["err_s"]), cc.x, cc.y,
                          cc.ax0, cc.ay0, self.s * self.s, dls, *p.kernel_args(), float(p.core),
                          rmax, table, gsup, hsup, rtrunc, jump, tol, self.ps * self.ps, out,
                          busy, bound, bool(split), tval)
        idx = np.flatnonzero(busy == 1)
        n_fine = 0
        if idx.size and free and lk.interpolate:
            # the free deflection interpolated from the fine grid (one node per pixel) where its
            # bound holds: the interpolated-sampling bound is linear in E (plus the jumps)
            t = self.tileid[idx]
            e = self._memo["err_s"][t]
            ok = e > 0
            jmp = self.ps * self.ps * float(np.sum(jump)) * (1.0 + 1e-9)
            bf = np.where(ok, bound[idx] * (self._memo["err_f"][t] / np.where(ok, e, 1.0)) + jmp,
                          np.inf)
            ok &= bf <= tol[idx]
            fine = idx[ok]
            if fine.size:
                self._fine_sample(packs, fine, cc, out, dls, split or p, bool(split))
                bound[fine] = bf[ok]
                n_fine = int(fine.size)
                idx = idx[~ok]
        if idx.size:
            bound[idx] = 0.0
            self.exact_pixels(packs, idx, dls, split or p, bool(split), out)
        self.last_n_fine = n_fine
        self.last_n_tiles = int(tlist.size)
        self.last_n_exact = int(idx.size)
        self.last_n_busy = int(np.count_nonzero(busy))
        return (out if split else out[0]), bound

    def exact_pixels(self, packs, pix, dls, pack, split, out):
        """``out[:, pix]``: the pixels ``pix`` sampled s x s with the exact deflection (the full
        render's values there).

        Parameters
        ----------
        packs : mapping
            The free lens components (``state.packs``).
        pix : 1-D int array
            Flat pixel indices.
        dls : 1-D array (nsrc,)
        pack : SersicPack, or list of single-source SersicPack with ``split``
        split : bool
            One row of ``out`` per source (else their sum into row 0).
        out : 2-D float64 array (nrow, npix), e-/s per pixel
        """
        cc = self._cc
        nsub = self.s * self.s
        sub = (pix[:, None] * nsub + self.offsets[None, :]).ravel()
        tx, ty = cc.x[sub], cc.y[sub]
        ax, ay = cc.ax0[sub], cc.ay0[sub]
        rows = packs.get("dpie") if packs else None
        if rows is not None and rows[0].size:
            add_deflection(packs, tx, ty, ax, ay)
        _sample_into(out, pix, tx, ty, ax, ay, dls, pack, self.s, self.ps, split)

    def _fine_sample(self, packs, pix, cc, out, dls, p, split):
        """Sample the pixels ``pix`` s x s with the free deflection interpolated from the fine
        node grid (its nodes evaluated once per lens, where first needed)."""
        gxf0, gyf0, (nyf, nxf) = self.fine
        ny, nx = self.shape
        need = np.zeros(nyf * nxf, dtype=bool)
        mark_fine(np.ascontiguousarray(pix, dtype=np.int64), nx, nxf, need)
        gx, gy = self._memo["fine"]
        have = self._memo["fine_done"]
        at = np.flatnonzero(need & ~have)
        if at.size:
            r, q = np.divmod(at, nxf)
            vx, vy = np.zeros(at.size), np.zeros(at.size)
            add_deflection(packs, gxf0 + q * self.ps, gyf0 + r * self.ps, vx, vy)
            gx[at] = vx
            gy[at] = vy
            have[at] = True
            self.last_n_nodes += int(at.size)
        nsub = self.s * self.s
        sub = (pix[:, None] * nsub + self.offsets[None, :]).ravel()
        tx, ty = cc.x[sub], cc.y[sub]
        ax, ay = cc.ax0[sub].copy(), cc.ay0[sub].copy()
        _ki.bicubic_add(gx.reshape(nyf, nxf), gy.reshape(nyf, nxf), gxf0, gyf0, self.ps, tx, ty,
                        ax, ay)
        _sample_into(out, pix, tx, ty, ax, ay, dls, p, self.s, self.ps, split)

    def tile_pixels(self, tiles):
        """Flat indices of the pixels of the tiles ``tiles`` (1-D int array), tile by tile."""
        tiles = np.asarray(tiles, dtype=np.int64)
        start = self._tile_start[tiles]
        count = self._tile_start[tiles + 1] - start
        first = np.repeat(start - np.concatenate(([0], np.cumsum(count)[:-1])), count)
        return self._tile_order[first + np.arange(int(count.sum()))]

    def _free_nodes(self, packs, blist, hessian):
        """The free deflection (or Hessian) at the nodes that the tiles ``blist`` read (2-D
        arrays of the node grid; 0 at the other nodes)."""
        NX, NY, shape = self.nodes
        mask = np.zeros(NX.size, dtype=np.uint8)
        mark_nodes(np.ascontiguousarray(blist, dtype=np.int64), self.node_rect, shape[1], mask)
        outs, have = self._memo["nodes"][hessian], self._memo["done"][hessian]
        at = np.flatnonzero(mask.view(bool) & ~have)
        self.last_n_nodes += int(at.size)
        if at.size:
            x, y = NX[at], NY[at]
            vals = [np.zeros(at.size) for _ in outs]
            if hessian:
                add_hessian(packs, x, y, *vals)
            else:
                add_deflection(packs, x, y, *vals)
            for o, v in zip(outs, vals):
                o[at] = v
            have[at] = True
        return tuple(o.reshape(shape) for o in outs)
