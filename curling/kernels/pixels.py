"""Compiled loops of the pixelated likelihood over the pixels of an image.

Float64 (and bool) arrays in, floats out; the likelihood is :mod:`curling.likelihoods.pixelated`.
The Sérsic renderer is in :mod:`curling.kernels.sersic`, the proven fast render in
:mod:`curling.kernels.fast_render`, the
bicubic interpolation of deflections in :mod:`curling.kernels.interp`.

Reductions are fixed-order: the pixels are cut into chunks of ``CHUNK`` pixels whatever the number
of threads, each chunk is summed serially into its own partial sum, and the partial sums are added
serially in chunk order. The result is therefore bit-identical for any ``numba.set_num_threads``
(a plain ``s += ...`` inside ``prange`` lets each thread hold its own partial sum, so the rounding
depends on how many threads there are).
"""

import numpy as np
from numba import prange

from ._jit import pjit

__all__ = ["pixel_chi2", "CHUNK"]

#: pixels per partial sum of the fixed-order reductions (independent of the thread count)
CHUNK = 4096


@pjit
def pixel_chi2(model, data, inv_var, used):
    """``sum over used pixels of (data - model)^2 * inv_var`` (dimensionless).

    The sum is fixed-order (chunks of :data:`CHUNK` pixels, combined serially), so it does not
    depend on the number of Numba threads.

    Parameters
    ----------
    model, data : float64 (n,), e-/s per pixel
    inv_var : float64 (n,), (e-/s)^-2
        Inverse variance of each pixel.
    used : bool (n,)
        Pixels that count.
    """
    n = model.size
    nchunk = (n + CHUNK - 1) // CHUNK
    partial = np.zeros(nchunk)
    for c in prange(nchunk):
        s = 0.0
        for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            if used[i]:
                d = data[i] - model[i]
                s += d * d * inv_var[i]
        partial[c] = s
    total = 0.0
    for c in range(nchunk):
        total += partial[c]
    return total
