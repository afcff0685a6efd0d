"""Pixelated likelihood (paper Eq. 13): the lensed Sérsic light against the pixels.

``chi2 = sum_pixels (S_obs - S_model)^2 / sigma_pix^2`` over the unmasked pixels, where
``S_model`` is the sum over the sources of the Sérsic surface brightness at the ray-traced
positions of each pixel's ``s x s`` sub-pixels (mean times the pixel area, e-/s per pixel), with
the sources' parameters fixed (or, with ``free_sources``, their shapes sampled and their fluxes
solved linearly: :mod:`curling.likelihoods._source_light`), optionally convolved with the
image's PSF.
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

from ..data.pixels import PixelImage
from ..kernels.pixels import pixel_chi2
from ..sources import Sersic, SersicPack
from . import _source_light as _sl
from .base import Likelihood

__all__ = ["Pixelated"]


def _free_sources(lk, sources, free, priors):
    """The free-source machinery (:class:`_source_light.SourceLight`), None when fixed."""
    if free is False or free is None:
        if priors:
            raise ValueError("pixelated: source_priors given with free_sources=False; free the "
                             "sources (free_sources=True or a list of names) or drop the priors")
        return None
    p = lk.pack
    light = _sl.SourceLight(p.sources, free, priors, p.zero_point, p.truncation, p.core,
                            "pixelated")
    light.check_priors(light.priors)
    return light


class Pixelated(Likelihood):
    """Pixel-by-pixel chi2 of the lensed Sérsic sources against a :class:`PixelImage`.

    Parameters
    ----------
    image : PixelImage
        Data (e-/s per pixel, sky subtracted), noise map (standard deviation per pixel), mask,
        optional PSF.
    sources : sequence of Sersic or SersicPack
        The sources (fixed parameters, or the start and the fixed values with ``free_sources``;
        their ``z`` sets each one's D_ls/D_s).
    subsample : int
        Sub-pixels per pixel side (must match the data; the mock clusters use 3).
    core : "auto", float (arcsec) or None
        Flux-conserving core of the Sérsic cusps (``"auto"``: two sub-pixel sides, as the mock
        data; see docs/sources.md).
    truncation : float
        Relative Sérsic truncation (see the module docstring); 0 for brute force.
    zero_point : float, AB mag
        Magnitude of 1 e-/s.
    method : {"fast", "full"}, optional
        ``"fast"`` (default): the proven fast render (module docstring): every pixel within
        ``tolerance x sigma_pix`` of the full ``s x s`` sampling, by a-priori bounds (with free
        sources at the solved fluxes). ``"full"``: every pixel sampled ``s x s`` with the exact
        deflection (the reference).
    tolerance : float (>= 0), units of the pixel's noise sigma
        tau of the fast render: ``|model - model(full s x s)| <= tau sigma_pix`` per pixel
        (with a PSF: ``tau min(sigma_pix)`` before the convolution, so that it holds after).
    exact : bool, optional
        ``True``: the same as ``method="full"``; ``False``: ``method="fast"``.
    adaptive : bool, optional
        Former name of the choice: ``True`` for ``"fast"``, ``False`` for ``"full"``.
    interpolate : bool
        Fast render: evaluate the free dPIE components' deflection exactly on a node grid of
        spacing ``interp_step`` pixels and interpolate it (bicubic) to the pixel centres and the
        sub-pixels, with its proven error bound; False: exact free deflection at the pixel
        centres (one deflection of the field per call).
    interp_step : int >= 1
        Node spacing in pixels.
    interp_max_error : float, arcsec, optional
        Largest proven interpolation error (over the blocks) accepted in a call (default
        ``0.01 * pixel_scale``); above it the free deflection is evaluated exactly at the pixel
        centres for that call.
    block : int >= 1, optional
        Side (pixels) of the blocks on which the free deflection's derivatives are bounded
        (default: 16, doubled until the image has at most 1024 blocks: the bounds cost per
        block, while the interpolation error they bound falls as the fourth power of the pixel
        size).
    tile : int >= 1
        Side (pixels) of the tiles that the fast render classifies (empty, passed at the pixel
        centres, or bounded pixel by pixel); the largest common divisor with ``block`` is used.
    n_table : int
        Nodes of the radial tables of the sources (:meth:`SersicPack.radial_tables`).
    free_sources : bool or list of str
        False (default): the sources are fixed at their input values, fluxes included (the
        paper's setting). True: every shape parameter of every source is free
        (``"source<k>.x"``, ``.y``, ``.r_eff``, ``.n``, ``.q``, ``.phi``, sources numbered from 1
        in the order given) and the fluxes are solved linearly at each call (non-negative
        weighted least squares; the log-likelihood is the profile likelihood, docs/likelihoods.md).
        A list of such names frees only those (an empty list solves only the fluxes). With the
        fast render each source is rendered at unit flux with its tolerance divided by an upper
        guess of its flux, and the bound at the solved fluxes is checked (docs/likelihoods.md).
    source_priors : mapping ``{name: Prior}``, optional
        Priors of free source parameters replacing the defaults
        (:func:`curling.likelihoods._source_light.default_priors`: +- 1 arcsec in x, y;
        r_eff / 5 to 5 r_eff; n in [0.3, 6]; q in [0.05, 1]; phi +- 90 deg). Priors given to
        :class:`curling.Model` for the same names take precedence.
    """

    name = "pixelated"

    def __init__(self, image, sources, subsample=3, core="auto", truncation=1e-8,
                 zero_point=28.0, *, method=None, tolerance=1e-3, exact=None, adaptive=None,
                 interpolate=True, interp_step=3, interp_max_error=None, block=None, tile=4, n_table=4096,
                 free_sources=False, source_priors=None):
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
        method = "fast" if method is None else method
        if method not in ("fast", "full"):
            raise ValueError(f"pixelated: method must be 'fast' or 'full', got {method!r}")
        for nm, flag, meaning in (("exact", exact, ("full", "fast")),
                                  ("adaptive", adaptive, ("fast", "full"))):
            if flag is None:
                continue
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"pixelated: {nm} must be True, False or None, got {flag!r}")
            want = meaning[0] if flag else meaning[1]
            if method != "fast" and method != want:
                raise ValueError(f"pixelated: {nm}={flag} contradicts method={method!r}")
            method = want
        self.method = method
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
        self._fast = None
        self.interpolate = bool(interpolate)
        tau = float(tolerance)
        if not (math.isfinite(tau) and tau >= 0):
            raise ValueError(f"pixelated: tolerance (units of the pixel noise) must be finite and "
                             f">= 0, got {tolerance!r}")
        self.tolerance = tau
        if block is None:
            block = 16
            while math.ceil(image.shape[0] / block) * math.ceil(image.shape[1] / block) > 1024:
                block *= 2
        for nm, v in (("interp_step", interp_step), ("block", block), ("tile", tile)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"pixelated: {nm} must be an integer >= 1 (pixels), got {v!r}")
        self.interp_step = int(interp_step)
        self.block = int(block)
        self.tile = int(tile)
        ps = image.pixel_scale
        self.interp_max_error = 0.01 * ps if interp_max_error is None else float(interp_max_error)
        if not self.interp_max_error >= 0:
            raise ValueError(f"pixelated: interp_max_error must be >= 0 arcsec, got "
                             f"{interp_max_error!r}")
        self._noise = np.ascontiguousarray(noise, dtype=float)
        p = self.pack
        self._subpacks = [SersicPack.from_sources([src], p.zero_point, p.truncation, p.core)
                          for src in p.sources]
        self._tables = self.pack.radial_tables(int(n_table))
        self._jump = np.ascontiguousarray(
            np.where(np.isfinite(self._tables[3]), self.pack.truncation * self.pack.i_e, 0.0))
        self._lazy_bound = None
        self.last_bound = None
        #: proven interpolation error of the free deflection in the last fast call (arcsec,
        #: largest over the blocks; 0 when exact)
        self.last_interp_error = None
        #: pixels sampled s x s in the last fast call, and how many of them with the exact
        #: free deflection
        self.last_n_busy = None
        self.last_n_exact = None
        self._light = _free_sources(self, sources, free_sources, source_priors)
        #: the free source parameters (a tuple of names; False: the sources are fixed)
        self.free_sources = False if self._light is None else self._light.names

    @property
    def last_bound(self):
        """Per-pixel bound (e-/s per pixel, the image's shape) of the last fast render against
        the full s x s sampling (None after a full one); after a fast :meth:`chi2` it is built
        when first read."""
        if self._lazy_bound is not None:
            fast, record = self._lazy_bound
            self._last_bound = fast.bound_image(record).reshape(self.image.shape)
            self._lazy_bound = None
        return self._last_bound

    @last_bound.setter
    def last_bound(self, value):
        self._lazy_bound = None
        self._last_bound = value

    @property
    def adaptive(self):
        """True when the fast render is used (``method == "fast"``)."""
        return self.method == "fast"

    def setup(self, context):
        """Cache the fixed components' deflection at every sub-pixel (and, for the fast render,
        at the pixel centres, with the per-pixel spreads and the node grid)."""
        from ._fast_render import FastRender
        self.nuisance = {} if self._light is None else dict(self._light.priors)
        bad = [z for z in self.redshifts if not z > context.z_lens]
        if bad:
            raise ValueError(f"pixelated: sources at z = {bad} are not behind the lens "
                             f"(z_lens = {context.z_lens})")
        tx, ty = self.image.subpixel_coordinates(self.subsample)
        self._cache = context.fast.at(tx, ty)
        self._fast = FastRender(self, context, self._cache) if self.method == "fast" else None

    def model_image(self, state):
        """The model image (e-/s per pixel, shape of the data) at ``state`` (with free sources:
        at the solved fluxes, :attr:`source_fluxes`)."""
        from ..simulate import convolve, render_pixels
        if self._light is not None:
            if not _sl.free_chi2(self, state) < math.inf:
                raise ValueError(f"pixelated: source parameters outside their domain at "
                                 f"{state.params}")
            lb = self._light.last_bound
            self.last_bound = None if lb is None else lb.reshape(self.image.shape)
            return self._light.model.reshape(self.image.shape).copy()
        packs = state.packs
        dls = np.asarray(state.dls_ds, dtype=float)
        if self._fast is not None and all(k == "dpie" for k in packs):
            img, bound = self._fast.image(self, packs, dls)
            self.last_bound = bound.reshape(self.image.shape)
            self.last_interp_error = self._fast.last_interp_error
            self.last_n_busy = self._fast.last_n_busy
            self.last_n_exact = self._fast.last_n_exact
        else:
            c = self._cache
            ax, ay = c.deflection_unit(packs)
            img = render_pixels(c.x, c.y, ax, ay, dls, self.pack, self.subsample,
                                self.image.pixel_scale)
            self.last_bound = None
        img = img.reshape(self.image.shape)
        if self.image.psf is not None:
            img = convolve(img, self.image.psf)
        return img

    def source_images(self, state):
        """Each source's model image at unit I_e, with its error bound (the renders are linear
        in the source's amplitude: multiply both by I_e, or by a fitted amplitude).

        Parameters
        ----------
        state : State

        Returns
        -------
        images : array (nsrc, ny, nx), e-/s per pixel per (e-/s/arcsec^2) of I_e
            PSF-convolved when the image has a PSF.
        bounds : array (nsrc, ny, nx), same unit
            Bound of ``|image - image(full s x s sampling)|`` per pixel (0 with
            ``method="full"``; each source is rendered with the tolerance ``tau sigma_pix`` at
            its own amplitude).
        """
        from ..simulate import convolve, render_pixels
        packs = state.packs
        dls = np.asarray(state.dls_ds, dtype=float)
        ny, nx = self.image.shape
        imgs = np.empty((len(self.pack), ny, nx))
        bnds = np.zeros((len(self.pack), ny, nx))
        fast = self._fast is not None and all(k == "dpie" for k in packs)
        ax = ay = None
        for k, sub in enumerate(self._subpacks):
            if fast:
                img, bound = self._fast.image(self, packs, dls, source=k)
                bnds[k] = bound.reshape(ny, nx) / sub.i_e[0]
            else:
                if ax is None:
                    ax, ay = self._cache.deflection_unit(packs)
                c = self._cache
                img = render_pixels(c.x, c.y, ax, ay, np.ascontiguousarray(dls[k:k + 1]), sub,
                                    self.subsample, self.image.pixel_scale)
            img = img.reshape(ny, nx)
            if self.image.psf is not None:
                img = convolve(img, self.image.psf)
            imgs[k] = img / sub.i_e[0]
        return imgs, bnds

    def chi2(self, state):
        """The pixel chi2 at ``state``."""
        if self._light is not None:
            return _sl.free_chi2(self, state)
        packs = state.packs
        if self._fast is not None and self.image.psf is None and all(k == "dpie" for k in packs):
            # the fast render's chi2 over the lit tiles only (the other pixels are 0)
            c2, record = self._fast.chi2(self, packs, np.asarray(state.dls_ds, dtype=float))
            self.last_bound = None
            self._lazy_bound = (self._fast, record)
            self.last_interp_error = self._fast.last_interp_error
            self.last_n_busy = self._fast.last_n_busy
            self.last_n_exact = self._fast.last_n_exact
            return c2
        m = np.ascontiguousarray(self.model_image(state).ravel())
        return pixel_chi2(m, self._data, self._inv_var, self._used)

    def log_likelihood(self, state):
        """``-0.5 (chi2 + sum ln 2 pi sigma^2)``."""
        return -0.5 * (self.chi2(state) + self.lhood0)

    # -- free sources (curling/likelihoods/_source_light.py) ---------------------------------
    @property
    def source_fluxes(self):
        """The fluxes (e-/s) solved in the last call with free sources (None when fixed)."""
        return None if self._light is None else self._light.amplitudes.copy()

    def start_values(self):
        """The input values of the free source parameters (``{name: float}``; a start for
        fits, the centre of most default priors)."""
        return {} if self._light is None else self._light.input_values()

    def _subpixel_rays(self, state):
        """Sub-pixel centres and the full deflection there (arcsec, D_ls/D_s = 1), flat."""
        c = self._cache
        ax, ay = c.deflection_unit(state.packs)
        return c.x, c.y, ax, ay

    kind = "pixelated"
    #: the blind start's chain: the source plane (finite almost everywhere), then the image
    #: plane, whose optimum lies in the pixelated mode's basin (docs/sampling.md)
    presearch = ("source_plane", "image_plane")

    @classmethod
    def for_cluster(cls, cluster, observations=None, **options):
        """The pixelated likelihood of a mock cluster's observed image and modelling sources.

        Parameters
        ----------
        cluster : curling.clusters.MockCluster
        observations : mapping, optional
            ``observations["pixel_image"]`` replaces ``cluster.pixel_image`` (the observed
            400 x 400 image).
        **options
            Constructor options (``image`` and ``sources`` take precedence; the default sources
            are the cluster's modelling sources, sampled like the data).

        Returns
        -------
        Pixelated
        """
        if "image" not in options:
            options["image"] = cls._observed(cluster, observations, "pixel_image")
        if "sources" not in options:
            options["sources"] = [s.sersic() for s in cluster.modelling_sources]
        return cls._build(options)
