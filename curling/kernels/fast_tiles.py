"""Sparse bookkeeping of the proven fast render (the renderer is :mod:`curling.kernels.fast_render`,
the Python side :mod:`curling.likelihoods._fast_render`).

The per-call work of the fast render follows the lensed light: these kernels visit only the lists
of tiles (or pixels) that a call renders, never the whole image.

* :func:`collect_nodes` and :func:`collect_fine` list the interpolation nodes that the listed
  tiles (pixels) read and that are not yet evaluated for the current lens: a node is evaluated
  once per lens, marked by the lens's generation number in a stamp array (no array of the size of
  the node grid is cleared per call).
* :func:`tiles_chi2` is the pixel chi2 over the listed tiles, relative to the chi2 of a zero model
  on them: the chi2 of the whole image is the cached chi2 of the zero model plus this sum (the
  pixels of the other tiles are exactly 0).

Sums are fixed-order (one partial sum per tile, added serially in list order), so the results do
not depend on the number of threads.
"""
import numpy as np
from numba import prange

from ._jit import jit, pjit

__all__ = ["collect_nodes", "collect_fine", "tiles_chi2", "tile_zero_chi2"]


@jit
def collect_nodes(tiles, rect, nnx, stamp, gen, out):
    """The nodes that the tiles ``tiles`` interpolate from and whose stamp is not ``gen``.

    Parameters
    ----------
    tiles : 1-D int64 array
        Tile indices.
    rect : 2-D int64 array (ntiles, 4)
        First and last node column, first and last node row of each tile's stencils.
    nnx : int
        Node columns.
    stamp : 1-D int64 array (nodes,)
        Generation of the lens at which each node was last evaluated; the listed nodes are set
        to ``gen``.
    gen : int
        The current lens's generation.
    out : 1-D int64 array (nodes,)
        The listed flat node indices (written from 0).

    Returns
    -------
    int
        Number of nodes listed.
    """
    n = 0
    for t in range(tiles.size):
        b = tiles[t]
        for i in range(rect[b, 2], rect[b, 3] + 1):
            for j in range(rect[b, 0], rect[b, 1] + 1):
                q = i * nnx + j
                if stamp[q] != gen:
                    stamp[q] = gen
                    out[n] = q
                    n += 1
    return n


@jit
def collect_fine(pix, nx, nxf, stamp, gen, out):
    """The nodes of the fine grid (one node per pixel, node (0, 0) two pixels before pixel
    (0, 0)) that the bicubic stencils of the sub-pixels of the pixels ``pix`` read (5 x 5 nodes
    per pixel ``i nx + j``: ``(i + a) nxf + j + b``, a, b in 0..4) and whose stamp is not
    ``gen``; as :func:`collect_nodes`.

    Parameters
    ----------
    pix : 1-D int64 array
        Flat pixel indices.
    nx, nxf : int
        Pixels and fine nodes along x.
    stamp : 1-D int64 array (fine nodes,)
    gen : int
    out : 1-D int64 array (fine nodes,)

    Returns
    -------
    int
        Number of nodes listed.
    """
    n = 0
    for t in range(pix.size):
        i = pix[t] // nx
        j = pix[t] - i * nx
        for a in range(5):
            r = (i + a) * nxf + j
            for b in range(5):
                q = r + b
                if stamp[q] != gen:
                    stamp[q] = gen
                    out[n] = q
                    n += 1
    return n


@pjit
def tile_zero_chi2(order, start, data, inv_var, used, out):
    """``out[t] = sum over the used pixels p of tile t of data_p^2 inv_var_p`` (the chi2 of a
    zero model on the tile; pixels in a fixed order).

    Parameters
    ----------
    order : 1-D int64 array (npix,)
        The pixels grouped by tile: tile t holds ``order[start[t]:start[t + 1]]``.
    start : 1-D int64 array (ntiles + 1,)
    data, inv_var : 1-D float64 arrays (npix,), e-/s per pixel and (e-/s)^-2
    used : 1-D bool array (npix,)
    out : 1-D float64 array (ntiles,) (written)
    """
    for t in prange(start.size - 1):
        s = 0.0
        for q in range(start[t], start[t + 1]):
            p = order[q]
            if used[p]:
                d = data[p]
                s += d * d * inv_var[p]
        out[t] = s


@pjit
def tiles_chi2(tiles, order, start, model, data, inv_var, used, zero):
    """``sum over the listed tiles of (sum over their used pixels of (data - model)^2 inv_var
    - zero[t])``: the change of the chi2 from a zero model when the listed tiles take ``model``
    (dimensionless; one partial sum per tile, added serially in list order).

    Parameters
    ----------
    tiles : 1-D int64 array
        Tile indices.
    order, start : 1-D int64 arrays
        The pixels grouped by tile (:func:`tile_zero_chi2`).
    model, data : 1-D float64 arrays (npix,), e-/s per pixel
        ``model`` is read at the pixels of the listed tiles only.
    inv_var : 1-D float64 array (npix,), (e-/s)^-2
    used : 1-D bool array (npix,)
    zero : 1-D float64 array (ntiles,)
        From :func:`tile_zero_chi2`.

    Returns
    -------
    float
    """
    n = tiles.size
    part = np.empty(n)
    for q in prange(n):
        t = tiles[q]
        s = 0.0
        for r in range(start[t], start[t + 1]):
            p = order[r]
            if used[p]:
                d = data[p] - model[p]
                s += d * d * inv_var[p]
        part[q] = s - zero[t]
    total = 0.0
    for q in range(n):
        total += part[q]
    return total
