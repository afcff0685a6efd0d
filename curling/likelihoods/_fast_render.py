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

The per-call work follows the lensed light: the blocks are classified first (one ray each) and
the tiles of the blocks that no light can reach are empty wholesale; only the tiles of the other
blocks get a ray of their own; only the pixels of the non-empty tiles are visited, and the chi2
of the empty pixels (a zero model) is cached per tile (:meth:`FastRender.chi2`). The node values,
the rays and the per-pixel arrays live in buffers kept across calls (a node or ray is marked by the
lens's generation number when evaluated), so no image-sized array is cleared per call.
"""
from __future__ import annotations

import math

import numpy as np

from ..data.pixels import pixel_centers
from ..kernels import dpie_bounds as _db
from ..kernels import interp as _ki
from ..kernels.fast_render import (
    CONSTANT,
    EMPTY,
    PASSED,
    PER_PIXEL,
    classify_blocks,
    classify_tiles,
    render_blocks,
)
from ..kernels.fast_tiles import collect_fine, collect_nodes, tile_zero_chi2, tiles_chi2
from ..mass.profiles import add_deflection, add_hessian
from ._render_tables import _cells, _sample_into, curvature_table, source_tables

__all__ = ["FastRender", "curvature_table", "source_tables"]

#: proven-bound forms of the block boxes: direct enclosure of M1 and of the second derivatives of
#: alpha, direct enclosure of its fourth derivatives
_FORMS = _db.FORMS_DIRECT | _db.FORMS_FIFTH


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
        self._make_supers(c, cache, xc, yc)
        self._zero_nodes = np.zeros((nny, nnx))
        #: the fine node grid (one node per pixel, two before the first pixel centre): origin
        #: (arcsec) and shape
        self.fine = (float(xc[0]) - 2.0 * ps, float(yc[0]) - 2.0 * ps, (ny + 6, nx + 6))
        self.last_n_fine = None
        self._zero_pix = np.zeros(nx * ny)
        self.last_n_empty_tiles = self.last_n_pass_tiles = self.last_n_tiles = None
        #: super-tiles found empty wholesale in the last call (their tiles get no ray)
        self.last_n_empty_supers = None
        #: free-deflection evaluations at nodes (deflection and Hessian) in the last call
        self.last_n_nodes = None
        self._memo = None
        # buffers kept across calls (allocated when first needed); entries are valid where
        # their stamp is the lens's generation (nodes, rays) or where the call writes them
        self._gen = 0
        self._buf = {}
        # the chi2 of a zero model per tile (its pixels in the order of ``tile_pixels``)
        self._zero_chi2 = np.empty(self.ntiles)
        tile_zero_chi2(self._tile_order, self._tile_start, lk._data, lk._inv_var, lk._used,
                       self._zero_chi2)
        self._zero_total = float(np.sum(self._zero_chi2))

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
        self.nty = nty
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
        self.trad = _group_max(rad, t_sub, nt)
        self.tspread = _group_max(spr, t_sub, nt)
        self.tmfix = _group_max(self.mfix, self.tileid, nt)
        self.tc2 = _group_max(self.c2, self.tileid, nt)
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

    def _make_supers(self, c, cache, xc, yc):
        """The super-tiles of ``S x S`` pixels (S = gcd(block, 4 tile): inside the blocks, a
        multiple of the tile) classified first: their reference pixels (the middle one), the
        maxima of the sub-pixel distances and fixed-deflection spreads about it, of
        ``|mean D_j|`` and ``mean |D_j|^2``, the smallest tolerance, their block, and their
        tiles (grouped: super-tile u holds ``_sup_tiles[_sup_start[u]:_sup_start[u + 1]]``)."""
        ny, nx = self.shape
        B, nsub = self.block, self.s * self.s
        S = math.gcd(B, 4 * self.tile)
        self.super = S
        j0, _ = _cells(nx, S)
        i0, _ = _cells(ny, S)
        nsx = j0.size
        ns = nsx * i0.size
        self.nsupers = ns
        UI, UJ = np.meshgrid(np.arange(ny) // S, np.arange(nx) // S, indexing="ij")
        supid = np.ascontiguousarray((UI * nsx + UJ).ravel())
        RI, RJ = np.meshgrid(np.minimum(i0 + S // 2, ny - 1), np.minimum(j0 + S // 2, nx - 1),
                             indexing="ij")
        self.spix = np.ascontiguousarray((RI * nx + RJ).ravel())
        self.sx = np.ascontiguousarray(c.x[self.spix])
        self.sy = np.ascontiguousarray(c.y[self.spix])
        BI, BJ = np.meshgrid(i0 // B, j0 // B, indexing="ij")
        #: block of each super-tile
        self.sup_blk = np.ascontiguousarray((BI * self.nbx + BJ).ravel())
        s_sub = np.repeat(supid, nsub)
        ref = self.spix[s_sub]
        self.srad = _group_max(np.hypot(cache.x - c.x[ref], cache.y - c.y[ref]), s_sub, ns)
        self.sspread = _group_max(np.hypot(cache.ax0 - c.ax0[ref], cache.ay0 - c.ay0[ref]),
                                  s_sub, ns)
        self.smfix = _group_max(self.mfix, supid, ns)
        self.sc2 = _group_max(self.c2, supid, ns)
        st = np.full(ns, np.inf)
        np.minimum.at(st, supid, self.tol)
        self.stol = np.ascontiguousarray(st)
        # the super-tile of each tile (its first pixel's)
        tile_sup = supid[self._tile_order[self._tile_start[:-1]]]
        self.tile_sup = np.ascontiguousarray(tile_sup)
        self._sup_tiles = np.argsort(tile_sup, kind="stable")
        self._sup_start = np.searchsorted(tile_sup[self._sup_tiles], np.arange(ns + 1))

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

    def _buffer(self, name, n, dtype=float, fill=None):
        """A buffer kept across calls (``fill``: its value when first allocated)."""
        a = self._buf.get(name)
        if a is None:
            a = np.empty(n, dtype=dtype) if fill is None else np.full(n, fill, dtype=dtype)
            self._buf[name] = a
        return a

    def _lens_part(self, lk, rows, packs, free):
        """What depends on the lens alone (kept while the free dPIE rows do not change, e.g.
        across the sources of one call): the block bounds (per block, and gathered to the
        tiles and the super-tiles), the blocks whose interpolation error is too large, the exact
        rays at the super-tiles' reference pixels; a new lens starts a new generation of the
        node values and tile rays (:meth:`_free_nodes`, :meth:`_tile_rays`)."""
        key = tuple(np.asarray(r).tobytes() for r in rows)
        if self._memo is not None and self._memo["key"] == key:
            return self._memo["part"]
        self._gen += 1
        c = self.centres
        nb, tb = self.nblocks, self.tile_blk
        sax = c.ax0[self.spix].copy()
        say = c.ay0[self.spix].copy()
        bad = np.zeros(nb, dtype=bool)
        err_f = err_s = np.zeros(nb)
        if free:
            m1, m2, d4 = self._block_bounds(rows)
            add_deflection(packs, self.sx, self.sy, sax, say)
            if lk.interpolate:
                h4 = 3.0 / 128.0 * self.h ** 4
                ex = h4 * (d4[:, 0] + 1.25 * d4[:, 1])
                ey = h4 * (d4[:, 2] + 1.25 * d4[:, 3])
                # + the rounding of the node values (a few ulps, times the weights' sum <= 25/16)
                rnd = 1e-14 * float(np.abs(sax - c.ax0[self.spix]).max()
                                    + np.abs(say - c.ay0[self.spix]).max() + 1.0)
                err = np.sqrt(ex * ex + ey * ey) * (1.0 + 1e-9) + rnd
                # the same bound on the fine grid (one node per pixel)
                err_f = (np.sqrt(ex * ex + ey * ey) * (self.ps / self.h) ** 4 * (1.0 + 1e-9)
                         + rnd)
                # blocks whose proven error is too large: the exact free deflection at their centres
                bad = err > lk.interp_max_error
                err_s = err
                # their centres are exact; the fine grid's error stands for it in the discs, which
                # then hold the fine-interpolated sub-pixel rays too
                err = np.where(bad, err_f, err)
            else:
                bad[:] = True
                err = np.zeros(nb)
        else:
            m1 = m2 = err = np.zeros(nb)
        su = self.sup_blk
        blk = tuple(np.ascontiguousarray(v[su]) for v in (m1, m2, err)) + (sax, say)
        tiles = tuple(np.ascontiguousarray(v[tb]) for v in (m1, m2, err, err_s, err_f)) \
            + (bad[tb],)
        part = (blk, tiles)
        self._memo = {"key": key, "part": part}
        return part

    def _tile_rays(self, packs, tiles, free):
        """The exact deflection (D_ls/D_s = 1) at the reference pixels of ``tiles`` (evaluated
        once per lens, kept in buffers)."""
        nt = self.ntiles
        axr = self._buffer("axr", nt)
        ayr = self._buffer("ayr", nt)
        stamp = self._buffer("ray_stamp", nt, np.int64, 0)
        new = tiles[stamp[tiles] != self._gen]
        if new.size:
            pix = self.tpix[new]
            fx, fy = self.centres.ax0[pix].copy(), self.centres.ay0[pix].copy()
            if free:
                add_deflection(packs, self.tx[new], self.ty[new], fx, fy)
            axr[new] = fx
            ayr[new] = fy
            stamp[new] = self._gen
        return axr, ayr

    def _classify(self, lk, packs, free, p, dls, rmax, table, gsup, hsup, rtrunc, tol_scale):
        """The state, bound and constant values of every tile: the super-tiles first (one ray
        each; a super-tile that no light can reach makes its tiles empty with its bound), then
        the tiles of the other super-tiles (one ray each)."""
        (sm1, sm2, serr, sax, say), (m1, m2, err, _es, _ef, _bad) = self._lens_part(
            lk, packs.get("dpie") if packs else (np.zeros(0),) * 8, packs, free)
        ns, nt, nsrc = self.nsupers, self.ntiles, len(p)
        area = self.ps * self.ps
        sstate = np.empty(ns, dtype=np.uint8)
        sbound = np.empty(ns)
        sval = np.empty((nsrc, ns))
        stol = self.stol * tol_scale if tol_scale != 1.0 else self.stol
        classify_blocks(self.sx, self.sy, sax, say, self.srad, self.sspread, self.smfix,
                        self.sc2, stol, sm1, sm2, serr, self.h, self.q2, self.q4, dls, p.x0, p.y0,
                        p.cos_p, p.sin_p, p.inv_q, float(p.core), rmax, table, gsup, hsup, rtrunc,
                        area, sstate, sbound, sval)
        lit = np.flatnonzero(sstate != EMPTY)
        self.last_n_empty_supers = int(ns - lit.size)
        start = self._sup_start[lit]
        count = self._sup_start[lit + 1] - start
        first = np.repeat(start - np.concatenate(([0], np.cumsum(count)[:-1])), count)
        sel = self._sup_tiles[first + np.arange(int(count.sum()))]
        state = np.zeros(nt, dtype=np.uint8)
        tbound = np.ascontiguousarray(sbound[self.tile_sup])
        tval = np.zeros((nsrc, nt))
        tmask = np.full(nt, -1, dtype=np.int64)
        if sel.size:
            axr, ayr = self._tile_rays(packs, sel, free)
            ttol = self.ttol[sel] * tol_scale if tol_scale != 1.0 else self.ttol[sel]
            st = np.empty(sel.size, dtype=np.uint8)
            tb = np.empty(sel.size)
            tv = np.empty((nsrc, sel.size))
            tm = np.empty(sel.size, dtype=np.int64)
            classify_tiles(self.tx[sel], self.ty[sel], axr[sel], ayr[sel], self.trad[sel],
                            self.tspread[sel], self.tmfix[sel], self.tc2[sel], ttol, m1[sel],
                            m2[sel], err[sel], self.h, self.q2, self.q4, dls, p.x0, p.y0, p.cos_p,
                            p.sin_p, p.inv_q, float(p.core), rmax, table, gsup, hsup, rtrunc,
                            area, st, tb, tv, tm)
            state[sel] = st
            tbound[sel] = tb
            tval[:, sel] = tv
            tmask[sel] = tm
        return state, tbound, tval, tmask
    def _render(self, lk, packs, dls, source, pack, tables, tol_scale, split, sparse):
        """The render of :meth:`image` into ``out`` (``sparse``: buffers kept across calls,
        valid at the pixels of the non-empty tiles only); returns ``(out, bound, ne)`` with
        ``ne`` the non-empty tiles (ascending)."""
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
        tol = self.tol * tol_scale if tol_scale != 1.0 else self.tol
        free = rows[0].size > 0
        nt = self.ntiles
        state, tbound, tval, tmask = self._classify(lk, packs, free, p, dls, rmax, table, gsup, hsup,
                                             rtrunc, tol_scale)
        _blk, (m1, m2, err, err_s, err_f, tbad) = self._memo["part"]
        ne = np.flatnonzero(state != EMPTY)
        st = state[ne]
        tlist = ne[(st == PASSED) | (st == PER_PIXEL)]
        nconst = int(np.count_nonzero(st == CONSTANT))
        self.last_n_const_tiles = nconst
        self.last_n_empty_tiles = int(nt - ne.size)
        self.last_n_pass_tiles = int(np.count_nonzero(st == PASSED))
        self.last_interp_error = float(err[tlist].max()) if tlist.size else 0.0
        self.last_n_nodes = 0
        if sparse:
            # the bound of the constant and passed tiles stays per tile (``tbound``)
            out = self._buffer("out", (1, npix), float, 0.0)
            bound = self._buffer("bound", npix, float, 0.0)
        else:
            out = np.zeros((ngroup, npix))
            bound = np.ascontiguousarray(tbound[self.tileid])
        busy = self._buffer("busy", npix, np.uint8, 0)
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
            axc = self._buffer("axc", npix)
            ayc = self._buffer("ayc", npix)
            if xlist.size:
                pix = self.tile_pixels(xlist)
                fx, fy = c.ax0[pix].copy(), c.ay0[pix].copy()
                add_deflection(packs, c.x[pix], c.y[pix], fx, fy)
                axc[pix] = fx
                ayc[pix] = fy
                texact[xlist] = 1
        elif tlist.size:
            # no free deflection: the centres are the fixed part, exactly (only read; writable
            # copies made once)
            if "axc_fix" not in self._buf:
                self._buf["axc_fix"], self._buf["ayc_fix"] = c.ax0.copy(), c.ay0.copy()
            axc, ayc = self._buf["axc_fix"], self._buf["ayc_fix"]
            texact[:] = 1
        cc = lk._cache
        if ne.size:
            ne_start = np.searchsorted(ne // self.ntx, np.arange(self.nty + 1))
            render_blocks(state, tbound, texact, nx, ny, self.tile, self.ntx, self.xc0,
                          self.yc0, self.ps, c.ax0, c.ay0, axc, ayc, gx, gy, self.gx0, self.gy0,
                          self.h, hxx, hxy, hyy, self.spread, self.mfix, self.sxx, self.sxy,
                          self.syy, self.c2, self.dmax, self.q2, self.q4, m2, err, err_s, cc.x,
                          cc.y, cc.ax0, cc.ay0, self.s * self.s, dls, *p.kernel_args(),
                          float(p.core), rmax, table, gsup, hsup, rtrunc, jump, tol,
                          self.ps * self.ps, out, busy, bound, bool(split), tval, ne, ne_start,
                          tmask)
        # only the per-pixel tiles have pixels sampled s x s and bounds of their own
        ppix = self.tile_pixels(tlist[state[tlist] == PER_PIXEL])
        bz = busy[ppix]
        idx = np.sort(ppix[bz == 1])
        n_fine = 0
        if idx.size and free and lk.interpolate:
            # the free deflection interpolated from the fine grid (one node per pixel) where its
            # bound holds: the interpolated-sampling bound is linear in E (plus the jumps)
            t = self.tileid[idx]
            e = err_s[t]
            ok = e > 0
            jmp = self.ps * self.ps * float(np.sum(jump)) * (1.0 + 1e-9)
            bf = np.where(ok, bound[idx] * (err_f[t] / np.where(ok, e, 1.0)) + jmp, np.inf)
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
        self.last_n_busy = int(np.count_nonzero(bz))
        return out, bound, ne, ppix, tbound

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
        out, bound, _ne, _pix, _tb = self._render(lk, packs, dls, source, pack, tables,
                                                  tol_scale, split, sparse=False)
        return (out if split else out[0]), bound

    def chi2(self, lk, packs, dls):
        """The pixel chi2 of the fast render of all the sources (no PSF), computed over the
        pixels of the non-empty tiles only: the cached chi2 of a zero model plus the change on
        those tiles (the other pixels are exactly 0). The image is not materialised; the bound
        per pixel is, on request (:meth:`bound_image` of the returned record).

        Parameters
        ----------
        lk : Pixelated
        packs : mapping
            The free lens components (``state.packs``).
        dls : 1-D array (nsrc,)

        Returns
        -------
        chi2 : float
        record : tuple
            What :meth:`bound_image` needs for the bound of this call (the tiles' bounds and the
            bounds of the pixels of the per-pixel tiles).
        """
        out, bound, ne, pix, tbound = self._render(lk, packs, dls, None, None, None, 1.0, None,
                                                   sparse=True)
        c2 = self._zero_total + tiles_chi2(ne, self._tile_order, self._tile_start, out[0],
                                           lk._data, lk._inv_var, lk._used, self._zero_chi2)
        return c2, (tbound, pix, bound[pix])

    def bound_image(self, record):
        """The bound per pixel (flat, e-/s per pixel) of a :meth:`chi2` call from its record."""
        tbound, pix, vals = record
        b = tbound[self.tileid]
        b[pix] = vals
        return b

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
        nf = nyf * nxf
        gx = self._buffer("fine_x", nf, float, 0.0)
        gy = self._buffer("fine_y", nf, float, 0.0)
        stamp = self._buffer("fine_stamp", nf, np.int64, 0)
        at = self._buffer("fine_list", nf, np.int64)
        n = collect_fine(np.ascontiguousarray(pix, dtype=np.int64), nx, nxf, stamp, self._gen,
                         at)
        if n:
            at = at[:n]
            r, q = np.divmod(at, nxf)
            vx, vy = np.zeros(n), np.zeros(n)
            add_deflection(packs, gxf0 + q * self.ps, gyf0 + r * self.ps, vx, vy)
            gx[at] = vx
            gy[at] = vy
            self.last_n_nodes += int(n)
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
        arrays of the node grid, kept across calls; only the nodes of this lens that the tiles
        read are valid)."""
        NX, NY, shape = self.nodes
        nn = NX.size
        tag = "hess" if hessian else "defl"
        outs = [self._buffer(f"{tag}{i}", nn, float, 0.0) for i in range(3 if hessian else 2)]
        stamp = self._buffer(f"{tag}_stamp", nn, np.int64, 0)
        lst = self._buffer("node_list", nn, np.int64)
        n = collect_nodes(np.ascontiguousarray(blist, dtype=np.int64), self.node_rect, shape[1],
                          stamp, self._gen, lst)
        self.last_n_nodes += int(n)
        if n:
            at = lst[:n]
            x, y = NX[at], NY[at]
            vals = [np.zeros(n) for _ in outs]
            if hessian:
                add_hessian(packs, x, y, *vals)
            else:
                add_deflection(packs, x, y, *vals)
            for o, v in zip(outs, vals):
                o[at] = v
        return tuple(o.reshape(shape) for o in outs)


def _group_max(v, at, n):
    """``out[g] = max(0, max of v[at == g])`` for g < n."""
    out = np.zeros(n)
    np.maximum.at(out, at, v)
    return np.ascontiguousarray(out)
