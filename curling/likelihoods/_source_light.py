"""Free Sérsic sources in the pixelated likelihood: shape parameters sampled, fluxes solved.

Each modelling source ``k`` (numbered from 1 in the order given) has the shape parameters
``source<k>.x``, ``.y`` (arcsec, source plane), ``.r_eff`` (arcsec, half-light semi-major axis),
``.n`` (Sérsic index), ``.q`` (axis ratio b/a) and ``.phi`` (degrees), the :class:`curling.Sersic`
parameters other than the magnitude and the redshift. Any subset of them may be free (nuisance
parameters of the likelihood, with the priors of :func:`default_priors` unless given); the others
keep their input values.

At every call the renderer gives each source's model image at unit total flux (1 e-/s), ``T_k``
(lensed, sub-pixel sampled and PSF-convolved like the data), and the fluxes ``a_k >= 0``
(e-/s) are the non-negative weighted least-squares solution
``a = argmin_{a >= 0} sum_p (d_p - sum_k a_k T_kp)^2 / sigma_p^2``
(:mod:`curling.kernels.nnls`). The log-likelihood returned is that of the best amplitudes, the
*profile* likelihood ``max_a lnL(shape, lens, a)``; no marginalisation term over the amplitudes
is added (docs/likelihoods.md). The flux is therefore never a sampled parameter.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..kernels import nnls as _kn
from ..parameters import Prior, Uniform
from ..sources import SersicPack
from . import _fast_render as _fr

__all__ = ["SHAPE_PARAMS", "SourceLight", "default_priors", "source_param_names", "free_chi2",
           "unit_images"]

#: the free-able shape parameters of a Sérsic source, in their order in theta
SHAPE_PARAMS = ("x", "y", "r_eff", "n", "q", "phi")

#: the domain of each shape parameter (a prior's support must lie inside it)
_DOMAIN = {"x": (-math.inf, math.inf), "y": (-math.inf, math.inf), "r_eff": (0.0, math.inf),
           "n": (0.0, math.inf), "q": (0.0, 1.0), "phi": (-math.inf, math.inf)}
_OPEN_LOW = {"r_eff", "n", "q"}


def source_param_names(nsrc):
    """``["source1.x", ..., "source<nsrc>.phi"]``: every shape parameter of ``nsrc`` sources.

    Parameters
    ----------
    nsrc : int
        Number of sources.
    """
    return [f"source{k + 1}.{p}" for k in range(int(nsrc)) for p in SHAPE_PARAMS]


def default_priors(sources):
    """The default priors of the free shape parameters, around the input sources.

    For a source with input values ``x, y, r_eff, n, q, phi``: ``x, y`` uniform within
    +- 1 arcsec; ``r_eff`` uniform in ``[r_eff / 5, 5 r_eff]``; ``n`` uniform in
    ``[min(0.3, n / 2), max(6, 2 n)]``; ``q`` uniform in ``[0.05, 1]``; ``phi`` uniform within
    +- 90 degrees (a half turn: every orientation once).

    Parameters
    ----------
    sources : sequence of Sersic
        The input sources (the start of the fit; their values are the user's, not a truth).

    Returns
    -------
    dict ``{"source<k>.<param>": Uniform}`` in the order of :func:`source_param_names`.
    """
    out = {}
    for k, s in enumerate(sources):
        p = f"source{k + 1}."
        out[p + "x"] = Uniform(s.x - 1.0, s.x + 1.0)
        out[p + "y"] = Uniform(s.y - 1.0, s.y + 1.0)
        out[p + "r_eff"] = Uniform(s.r_eff / 5.0, s.r_eff * 5.0)
        out[p + "n"] = Uniform(min(0.3, s.n / 2.0), max(6.0, 2.0 * s.n))
        out[p + "q"] = Uniform(0.05, 1.0)
        out[p + "phi"] = Uniform(s.phi - 90.0, s.phi + 90.0)
    return out


class SourceLight:
    """The free-source machinery of :class:`curling.likelihoods.pixelated.Pixelated`.

    Parameters
    ----------
    sources : tuple of Sersic
        The input sources (fixed values of the parameters that are not free).
    free : True or iterable of str
        ``True``: every shape parameter of every source (:func:`source_param_names`); else the
        names to free (``"source<k>.<param>"``, ``<param>`` in :data:`SHAPE_PARAMS`; an empty
        iterable frees none and only solves the fluxes).
    priors : mapping ``{name: Prior}``, optional
        Priors replacing the defaults of :func:`default_priors` (every key must be free).
    zero_point : float, AB mag
    truncation : float
        Relative Sérsic truncation of the renderer.
    core : float, arcsec
        Flux-conserving core radius of the renderer.
    owner : str
        Name used in error messages.
    """

    def __init__(self, sources, free, priors, zero_point, truncation, core, owner):
        self.sources = tuple(sources)
        nsrc = len(self.sources)
        allowed = source_param_names(nsrc)
        if free is True:
            names = list(allowed)
        else:
            if isinstance(free, str) or not hasattr(free, "__iter__"):
                raise TypeError(f"{owner}: free_sources must be False, True or a list of "
                                f"parameter names like 'source1.x', got {free!r}")
            names = [str(n) for n in free]
            bad = [n for n in names if n not in allowed]
            if bad:
                raise ValueError(f"{owner}: unknown source parameter(s) {bad} in free_sources; "
                                 f"allowed (for {nsrc} sources): 'source<k>.<param>' with k in "
                                 f"1..{nsrc} and param in {list(SHAPE_PARAMS)}")
            if len(set(names)) != len(names):
                raise ValueError(f"{owner}: free_sources lists a parameter twice: {names}")
            names = [n for n in allowed if n in names]  # canonical order
        given = {} if priors is None else priors
        if not isinstance(given, Mapping):
            raise TypeError(f"{owner}: source_priors must be a mapping {{name: Prior}}, got "
                            f"{type(given).__name__}")
        extra = [k for k in given if k not in names]
        if extra:
            raise ValueError(f"{owner}: source_priors for {extra}, which are not free; free "
                             f"source parameters: {names}")
        defaults = default_priors(self.sources)
        self.priors = {}
        for n in names:
            p = given.get(n, defaults[n])
            if not isinstance(p, Prior):
                raise TypeError(f"{owner}: the prior of {n!r} must be a curling Prior (Uniform, "
                                f"Normal, LogUniform), got {p!r}")
            self.priors[n] = p
        self.names = tuple(names)
        self.zero_point = float(zero_point)
        self.truncation = float(truncation)
        self.core = float(core)
        self._owner = owner
        # (source index, parameter) of each free name
        self._where = [(int(n.split(".")[0][6:]) - 1, n.split(".")[1]) for n in self.names]
        self._unit = [s.replace(mag=self.zero_point) for s in self.sources]
        self._packs = [self._pack(s) for s in self._unit]
        self._key = [None] * nsrc
        self.images = None
        self.model = None
        self.A = np.zeros((nsrc, nsrc))
        self.b = np.zeros(nsrc)
        #: the fluxes (e-/s) solved in the last call
        self.amplitudes = np.zeros(nsrc)
        #: upper guesses of the fluxes (e-/s) that set the fast render's tolerance per unit
        #: flux: twice the input fluxes at first, then :data:`GUESS_FACTOR` times the last solved
        #: ones or :data:`GUESS_DECAY` times the last guesses, whichever is larger (at least
        #: a twentieth of the input flux)
        self.flux_guess = np.array([2.0 * 10.0 ** (-0.4 * (s.mag - self.zero_point))
                                    for s in self.sources])
        self.flux_floor = 0.05 * self.flux_guess
        #: the bound (e-/s per pixel) of the last fast render of the sources' sum at the guessed
        #: fluxes, and each source's profile tables
        self.bound_sum = None
        self.tables = [None] * nsrc
        #: pixels of the last call given the exact sampling after the solve (0: none), and the
        #: fast renders of the last call (1 unless the guesses had to grow)
        self.last_n_patched = 0
        self.last_n_renders = 0
        #: bound (e-/s per pixel) of the last fast model against the full sampling
        self.last_bound = None

    def input_values(self):
        """``{name: input value}`` of the free parameters."""
        return {n: float(getattr(self.sources[k], par))
                for (k, par), n in zip(self._where, self.names)}

    def check_priors(self, priors):
        """Refuse priors whose support leaves a parameter's domain (``r_eff, n > 0``,
        ``0 < q <= 1``).

        Parameters
        ----------
        priors : mapping ``{name: Prior}``
            The priors the Model uses (the defaults or the user's).
        """
        for n, p in priors.items():
            if n not in self.names:
                continue
            par = n.split(".")[1]
            lo, hi = _DOMAIN[par]
            plo, phi_ = p.bounds
            low_bad = plo <= lo if par in _OPEN_LOW else plo < lo
            if low_bad or phi_ > hi:
                raise ValueError(f"{self._owner}: the prior {p!r} of {n!r} reaches outside its "
                                 f"domain ({'(' if par in _OPEN_LOW else '['}{lo}, {hi}]); give "
                                 f"a bounded prior inside it")

    def _pack(self, s):
        return SersicPack.from_sources([s], self.zero_point, self.truncation, self.core)

    def unit_packs(self, params):
        """One single-source :class:`SersicPack` per source at unit flux, with the free shape
        parameters taken from ``params`` (repacked only when a source's values change).

        Parameters
        ----------
        params : mapping ``{name: float}``
            The Model's parameters (``state.params``).
        Returns
        -------
        list of SersicPack, or None when a value is outside its domain (``r_eff, n > 0``,
        ``0 < q <= 1``: the log-likelihood is then ``-inf``)
        """
        changes = {}
        for (k, par), n in zip(self._where, self.names):
            v = params[n]
            if par in _OPEN_LOW and not (v > 0.0 and (par != "q" or v <= 1.0)):
                return None
            changes.setdefault(k, {})[par] = v
        for k, ch in changes.items():
            key = tuple(ch.values())
            if key != self._key[k]:
                self._packs[k] = self._pack(self._unit[k].replace(**ch))
                self._key[k] = key
        return self._packs

    def solve(self, images, data, inv_var, used, model):
        """Fluxes and chi2 of the unit images ``images`` (k, n) against the data.

        Parameters
        ----------
        images : float64 (k, n), e-/s per pixel per e-/s of flux
        data : float64 (n,), e-/s per pixel
        inv_var : float64 (n,), (e-/s)^-2
        used : bool (n,)
        model : float64 (n,), output
            The model image at the solved fluxes (e-/s per pixel).

        Returns
        -------
        float
            chi2 at the non-negative least-squares fluxes (stored in :attr:`amplitudes`, e-/s).
        """
        _kn.gram(images, data, inv_var, used, self.A, self.b)
        _kn.nnls_gram(self.A, self.b, self.amplitudes)
        return _kn.amplitude_chi2(images, self.amplitudes, data, inv_var, used, model)

    def sources_at(self, params, amplitudes=None):
        """The :class:`Sersic` sources at ``params`` with the solved fluxes as magnitudes.

        Parameters
        ----------
        params : mapping ``{name: float}``
        amplitudes : array (k,), e-/s, optional
            Default: those of the last call. A zero flux gives ``mag = inf``; such a source
            cannot be a :class:`Sersic` and is returned as None.

        Returns
        -------
        list of Sersic or None
        """
        amps = self.amplitudes if amplitudes is None else np.asarray(amplitudes, dtype=float)
        out = []
        for k, s in enumerate(self.sources):
            ch = {par: params[n] for (j, par), n in zip(self._where, self.names) if j == k}
            a = float(amps[k])
            if not a > 0:
                out.append(None)
                continue
            ch["mag"] = self.zero_point - 2.5 * math.log10(a)
            out.append(s.replace(**ch))
        return out


def unit_images(lk, state, packs):
    """Each source's model image at unit flux (k, npix): lensed, sub-pixel sampled and
    convolved with the PSF like the data (e-/s per pixel per e-/s of flux), full ``s x s``
    sampling with the exact deflection (the fast render's twin).

    Parameters
    ----------
    lk : Pixelated
        The likelihood (its sub-pixel rays: :meth:`Pixelated._subpixel_rays`).
    state : State
    packs : list of SersicPack
        One unit-flux single-source pack per source (:meth:`SourceLight.unit_packs`).
    """
    from ..simulate import convolve, render_pixels
    light = lk._light
    tx, ty, ax, ay = lk._subpixel_rays(state)
    dls = np.asarray(state.dls_ds, dtype=float)
    out = _image_buffer(lk, len(packs))
    img = lk.image
    for j, p in enumerate(packs):
        row = out[j]
        row[:] = 0.0
        render_pixels(tx, ty, ax, ay, dls[j:j + 1], p, lk.subsample, img.pixel_scale, out=row)
        if img.psf is not None:
            row[:] = convolve(row.reshape(img.shape), img.psf).ravel()
    light.bound_sum = None
    return out


def _image_buffer(lk, k):
    light = lk._light
    npix = lk._data.size
    if light.images is None or light.images.shape != (k, npix):
        light.images = np.zeros((k, npix))
    return light.images


def _fast_unit_images(lk, state, packs, flux):
    """The unit-flux images of every source from one fast render of their sum at the fluxes
    ``flux`` (e-/s, upper guesses), each source's light kept apart (``split``), into
    ``light.images``; the bound (e-/s per pixel) of that render's sum into ``light.bound_sum``.

    Source k's unit image is its row divided by ``flux[k]``, so at solved fluxes ``a`` the model
    ``sum_k a_k U_k`` is within ``sum_k (a_k / F_k) b_k <= max_k(a_k / F_k) * bound_sum`` of
    the full sampling, ``b_k`` the (unknown) share of source k in the summed bound."""
    from ..simulate import convolve
    light = lk._light
    out = _image_buffer(lk, len(packs))
    dls = np.asarray(state.dls_ds, dtype=float)
    img = lk.image
    ntab = lk._tables[1].shape[1] - 1
    for j, p in enumerate(packs):
        if light.tables[j] is None or light.tables[j][0] is not p:
            light.tables[j] = (p, _fr.source_tables(p, ntab))
    f = np.asarray(flux, dtype=float)
    subs = [SersicPack.stack([p], f[j:j + 1]) for j, p in enumerate(packs)]
    stacked = SersicPack.stack(packs, f)
    tabs = [light.tables[j][1] for j in range(len(packs))]
    # (rmax, table, gsup, rtrunc, hsup, jump): the profile tables scale with the flux
    tables = tuple(np.ascontiguousarray(np.concatenate(
        [t[i] * (f[j] if i in (1, 2, 4, 5) else 1.0) for j, t in enumerate(tabs)]))
        for i in range(6))
    im, bd = lk._fast.image(lk, state.packs, dls, pack=stacked, tables=tables, split=subs)
    for j in range(len(packs)):
        row = im[j] / f[j]
        if img.psf is not None:
            row = convolve(row.reshape(img.shape), img.psf).ravel()
        out[j] = row
    light.bound_sum = bd
    return out


#: the flux guesses of the next call: this times the solved fluxes
GUESS_FACTOR = 1.5
#: ... and at least this times the last guesses (an envelope of the fluxes over recent calls)
GUESS_DECAY = 0.9
#: at most this fraction of the rendered pixels is patched with the exact sampling after a
#: solve; beyond it the sum is rendered again at grown guesses
PATCH_MAX = 0.02


def _rendered_pixels(lk):
    """The number of pixels the fast render computed in the last call (not empty)."""
    f = lk._fast
    return max(1, (f.ntiles - f.last_n_empty_tiles) * f.tile * f.tile)


def free_chi2(lk, state):
    """The pixel chi2 at ``state`` with the fluxes solved (``inf`` outside the sources' domain).

    Parameters
    ----------
    lk : Pixelated
    state : State

    Returns
    -------
    float
        chi2 at the best non-negative fluxes (``lk._light.amplitudes``, e-/s); the model image
        is left in ``lk._light.model`` (e-/s per pixel, flat).
    """
    light = lk._light
    packs = light.unit_packs(state.params)
    if packs is None:
        return math.inf
    if light.model is None or light.model.size != lk._data.size:
        light.model = np.zeros(lk._data.size)
    if lk._fast is None or not all(k == "dpie" for k in state.packs):
        T = unit_images(lk, state, packs)
        return light.solve(T, lk._data, lk._inv_var, lk._used, light.model)
    # the fast render of the sum at fluxes F_k (upper guesses), every source kept apart: after
    # the solve, max_k(a_k / F_k) * bound <= tau sigma must hold at every pixel; where it does
    # not, those pixels take the exact s x s sampling (bound 0) and the fluxes are solved again
    # (without a PSF; with one, the guesses grow and the sum is rendered again); after three
    # rounds the full render, which has no error
    guess = light.flux_guess
    tol = lk._fast.tol
    psf = lk.image.psf is not None
    light.last_n_patched = 0
    light.last_n_renders = 0
    fresh = True
    for _ in range(3):
        if fresh:
            T = _fast_unit_images(lk, state, packs, guess)
            bound = light.bound_sum
            light.last_n_renders += 1
        chi2 = light.solve(T, lk._data, lk._inv_var, lk._used, light.model)
        a = light.amplitudes
        ratio = max(float(np.max(a / guess)), 0.0)
        bad = None if ratio <= 1.0 else np.flatnonzero(ratio * bound > tol * (1.0 + 1e-12))
        if bad is None or bad.size == 0:
            light.last_bound = ratio * bound
            guess[:] = np.maximum(np.maximum(GUESS_FACTOR * a, GUESS_DECAY * guess),
                                  light.flux_floor)
            return chi2
        if psf or bad.size > PATCH_MAX * _rendered_pixels(lk):
            # many pixels (or a PSF): render the sum again at grown guesses
            low = a > guess
            guess[low] = GUESS_FACTOR * a[low]
            fresh = True
            continue
        lk._fast.exact_pixels(state.packs, bad, np.asarray(state.dls_ds, dtype=float), packs,
                              True, T)
        bound[bad] = 0.0
        light.last_n_patched = int(bad.size)
        fresh = False
    T = unit_images(lk, state, packs)
    light.last_bound = None
    return light.solve(T, lk._data, lk._inv_var, lk._used, light.model)
