"""Pixelated likelihood (paper Eq. 13; SPEC 5): the lensed Sérsic light against the pixels.

``chi2 = sum_pixels (S_obs - S_model)^2 / sigma_pix^2`` over the unmasked pixels, where
``S_model`` is the sum over the sources of the Sérsic surface brightness at the ray-traced
positions of each pixel's ``s x s`` sub-pixels (mean times the pixel area, e-/s per pixel), with
the sources' parameters fixed, optionally convolved with the image's PSF.
``lnL = -0.5 (chi2 + sum ln(2 pi sigma_pix^2))`` (the Gaussian normalisation, constant for a
given data set).

Speed (what is cached and what is not):

* the fixed components' deflection at every sub-pixel is computed once in :meth:`Pixelated.setup`;
* a call adds the free components' deflection at the sub-pixels (one kernel call), rescales it
  per source by the sampled ``D_ls/D_s`` inside the renderer and evaluates the Sérsic light
  (:func:`curling.simulate.render_pixels`);
* the model must use the same sub-pixel sampling and source core as the data (``subsample``,
  ``core``: the mock clusters are rendered with ``subsample=3`` and ``core="auto"``).

The shortcut ``truncation`` (no light where a Sérsic falls below ``truncation * I_e``) changes a
pixel by at most ``truncation * sum_k I_e,k * pixel area``; that bound is checked against the
brute force (``truncation=0``) in the tests.
"""
from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..data.pixels import PixelImage
from ..kernels._jit import pjit
from ..sources import Sersic, SersicPack
from .base import Likelihood

__all__ = ["Pixelated", "pixel_chi2"]


@pjit
def pixel_chi2(model, data, inv_var, used):
    """``sum over used pixels of (data - model)^2 * inv_var`` (1-D float64 / bool arrays)."""
    s = 0.0
    for i in prange(model.size):
        if used[i]:
            d = data[i] - model[i]
            s += d * d * inv_var[i]
    return s


class Pixelated(Likelihood):
    """Pixel-by-pixel chi2 of the lensed Sérsic sources against a :class:`PixelImage`.

    Parameters
    ----------
    image : PixelImage
        Data (e-/s per pixel, sky subtracted), noise map (standard deviation per pixel), mask,
        optional PSF.
    sources : sequence of Sersic or SersicPack
        The sources (fixed parameters; their ``z`` sets each one's D_ls/D_s).
    subsample : int
        Sub-pixels per pixel side (must match the data; the mock clusters use 3).
    core : "auto", float (arcsec) or None
        Flux-conserving core of the Sérsic cusps (``"auto"``: two sub-pixel sides, as the mock
        data; see docs/sources.md).
    truncation : float
        Relative Sérsic truncation (see the module docstring); 0 for brute force.
    zero_point : float, AB mag
        Magnitude of 1 e-/s.
    """

    name = "pixelated"

    def __init__(self, image, sources, subsample=3, core="auto", truncation=1e-8,
                 zero_point=28.0):
        from ..simulate import _core_radius, _pack
        if not isinstance(image, PixelImage):
            raise TypeError(f"pixelated: image must be a curling.PixelImage, got "
                            f"{type(image).__name__}")
        if isinstance(subsample, bool) or not isinstance(subsample, (int, np.integer)) \
                or subsample < 1:
            raise ValueError(f"pixelated: subsample must be an integer >= 1, got {subsample!r}")
        if isinstance(sources, (Sersic, SersicPack)):
            sources = [sources] if isinstance(sources, Sersic) else sources
        if not isinstance(sources, SersicPack) and len(tuple(sources)) == 0:
            raise ValueError("pixelated: give at least one Sersic source")
        self.image = image
        self.subsample = int(subsample)
        rc = _core_radius(core, image.pixel_scale, self.subsample, "pixelated")
        self.pack = _pack(sources, zero_point, truncation, "pixelated", rc)
        self.redshifts = np.asarray(self.pack.z, dtype=float)
        self.nuisance = {}
        self._data = np.ascontiguousarray(image.data.ravel(), dtype=float)
        self._used = np.ascontiguousarray(image.used.ravel())
        noise = image.noise.ravel()
        self._inv_var = np.ascontiguousarray(1.0 / noise ** 2)
        self.n_pixels = int(self._used.sum())
        self.lhood0 = float(np.sum(np.log(2.0 * math.pi * noise[self._used] ** 2)))
        self._cache = None

    def setup(self, context):
        """Cache the fixed components' deflection at every sub-pixel."""
        bad = [z for z in self.redshifts if not z > context.z_lens]
        if bad:
            raise ValueError(f"pixelated: sources at z = {bad} are not behind the lens "
                             f"(z_lens = {context.z_lens})")
        tx, ty = self.image.subpixel_coordinates(self.subsample)
        self._cache = context.fast.at(tx, ty)

    def model_image(self, state):
        """The model image (e-/s per pixel, shape of the data) at ``state``."""
        from ..simulate import convolve, render_pixels
        c = self._cache
        ax, ay = c.deflection1(state.packs)
        img = render_pixels(c.x, c.y, ax, ay, np.asarray(state.dls_ds, dtype=float), self.pack,
                            self.subsample, self.image.pixel_scale)
        img = img.reshape(self.image.shape)
        if self.image.psf is not None:
            img = convolve(img, self.image.psf)
        return img

    def chi2(self, state):
        """The pixel chi2 at ``state``."""
        m = np.ascontiguousarray(self.model_image(state).ravel())
        return pixel_chi2(m, self._data, self._inv_var, self._used)

    def log_likelihood(self, state):
        """``-0.5 (chi2 + sum ln 2 pi sigma^2)``."""
        return -0.5 * (self.chi2(state) + self.lhood0)
