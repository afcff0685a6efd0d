"""Light profiles of the lensed sources: the elliptical Sérsic profile (docs/sources.md).

Convention (Sérsic 1963; Ciotti & Bertin 1999; Graham & Driver 2005)::

    I(R) = I_e exp(-b_n [(R/R_e)^(1/n) - 1]),      R^2 = x'^2 + (y'/q)^2,

with x' along the major axis at the angle ``phi`` (degrees counter-clockwise from +x), ``R_e`` the
half-light *semi-major* axis, ``b_n = gammaincinv(2n, 1/2)`` exact (so that half of the light lies
inside the ellipse ``R = R_e``), and the total flux

    F = 2 pi n q R_e^2 I_e e^(b_n) Gamma(2n) / b_n^(2n),     F = 10^(-0.4 (m - zero_point)) e-/s.

A :class:`Sersic` is an immutable declaration; many of them are packed into one struct of arrays
(:class:`SersicPack`) for the Numba kernels of :mod:`curling.kernels.sersic`. See ``docs/sources.md``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy import special

from ._validate import real as _real
from .kernels import sersic as _ks

__all__ = ["Sersic", "SersicPack", "sersic_b", "flux_from_mag", "DEFAULT_TRUNCATION",
           "ZERO_POINT"]

#: AB zero point of the JWST-like images (1 e-/s at m = 28.0; docs/sources.md)
ZERO_POINT = 28.0
#: default truncation: no light where the profile is below this fraction of I_e
DEFAULT_TRUNCATION = 1e-8


def sersic_b(n):
    """Exact Sérsic ``b_n = gammaincinv(2n, 1/2)`` (dimensionless): ``gamma(2n, b_n) = Gamma(2n)/2``.

    Parameters
    ----------
    n : float or array, dimensionless (> 0)
        Sérsic index.
    """
    n = np.asarray(n, dtype=float)
    if np.any(~np.isfinite(n)) or np.any(n <= 0):
        raise ValueError(f"Sérsic index n must be finite and > 0, got {n}")
    out = special.gammaincinv(2.0 * n, 0.5)
    return float(out) if out.ndim == 0 else out


def flux_from_mag(mag, zero_point=ZERO_POINT):
    """Flux in e-/s of an AB magnitude: ``10^(-0.4 (mag - zero_point))``.

    Parameters
    ----------
    mag : float or array, AB mag
    zero_point : float, AB mag
        Magnitude giving 1 e-/s (28.0 for the JWST-like images).
    """
    zp = _real("zero_point", zero_point, "flux_from_mag")
    return 10.0 ** (-0.4 * (np.asarray(mag, dtype=float) - zp))


def _truncation(truncation, owner):
    t = _real("truncation", truncation, owner)
    if not 0.0 <= t < 1.0:
        raise ValueError(f"{owner}: truncation (fraction of I_e below which the light is "
                         f"dropped) must be in [0, 1), got {t}; 0 disables the truncation")
    return t


def _core(core, owner):
    rc = _real("core", core, owner, "arcsec")
    if rc < 0:
        raise ValueError(f"{owner}: core (arcsec) must be >= 0, got {rc}")
    return rc


@dataclass(frozen=True)
class Sersic:
    """An elliptical Sérsic source (docs/sources.md).

    Parameters
    ----------
    x, y : float, arcsec
        Centre in the source plane (Lenstool's frame, x to the West).
    mag : float, AB mag
        Total magnitude (the flux is ``10^(-0.4 (mag - zero_point))`` e-/s).
    r_eff : float, arcsec (> 0)
        Half-light radius along the *semi-major* axis, R_e.
    n : float, dimensionless (> 0)
        Sérsic index (0.5 Gaussian, 1 exponential, 4 de Vaucouleurs).
    q : float, dimensionless in (0, 1]
        Axis ratio b/a of the isophotes.
    phi : float, degrees
        Position angle of the major axis, counter-clockwise from +x.
    z : float (> 0)
        Source redshift.

    Notes
    -----
    Astropy quantities are accepted for x, y, r_eff (angles) and phi (angle).
    """

    x: float
    y: float
    mag: float
    r_eff: float
    n: float
    q: float
    phi: float
    z: float
    _b: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        own = "Sersic"
        for p, unit in (("x", "arcsec"), ("y", "arcsec"), ("mag", None), ("r_eff", "arcsec"),
                        ("n", None), ("q", None), ("phi", "deg"), ("z", None)):
            object.__setattr__(self, p, _real(p, getattr(self, p), own, unit))
        if self.r_eff <= 0:
            raise ValueError(f"{own}: r_eff (half-light semi-major axis, arcsec) must be > 0, "
                             f"got {self.r_eff}")
        if self.n <= 0:
            raise ValueError(f"{own}: Sérsic index n must be > 0, got {self.n}")
        if not 0.0 < self.q <= 1.0:
            raise ValueError(f"{own}: axis ratio q must be in (0, 1], got {self.q} (give the "
                             f"minor/major ratio and put the orientation in phi)")
        if self.z <= 0:
            raise ValueError(f"{own}: source redshift z must be > 0, got {self.z}")
        object.__setattr__(self, "_b", sersic_b(self.n))

    # -- parameters -----------------------------------------------------------------------
    param_names = ("x", "y", "mag", "r_eff", "n", "q", "phi", "z")

    def replace(self, **changes):
        """A copy with some parameters changed."""
        unknown = set(changes) - set(self.param_names)
        if unknown:
            raise ValueError(f"Sersic: unknown parameter(s) {sorted(unknown)}; allowed: "
                             f"{list(self.param_names)}")
        return dataclasses.replace(self, **changes)

    @property
    def params(self):
        """``{name: value}`` of the eight parameters."""
        return {p: getattr(self, p) for p in self.param_names}

    @property
    def b_n(self):
        """``b_n = gammaincinv(2n, 1/2)`` (dimensionless)."""
        return self._b

    # -- photometry -----------------------------------------------------------------------
    def total_flux(self, zero_point=ZERO_POINT):
        """Total flux ``10^(-0.4 (mag - zero_point))`` in e-/s.

        Parameters
        ----------
        zero_point : float, AB mag
            Magnitude of 1 e-/s.
        """
        return float(flux_from_mag(self.mag, zero_point))

    def flux_per_I_e(self):
        """``F / I_e = 2 pi n q R_e^2 e^(b_n) Gamma(2n) / b_n^(2n)`` in arcsec^2."""
        n, b = self.n, self._b
        # in logs: Gamma(2n) / b^(2n) overflows separately for large n
        return 2.0 * math.pi * n * self.q * self.r_eff ** 2 * math.exp(
            b + special.gammaln(2.0 * n) - 2.0 * n * math.log(b))

    def I_e(self, zero_point=ZERO_POINT):
        """Surface brightness at the half-light ellipse, e-/s/arcsec^2.

        Parameters
        ----------
        zero_point : float, AB mag
        """
        return self.total_flux(zero_point) / self.flux_per_I_e()

    def intensity(self, x, y, zero_point=ZERO_POINT, core=0.0):
        """Surface brightness at source-plane positions (no truncation).

        Parameters
        ----------
        x, y : float or array (same shape), arcsec
            Source-plane positions.
        zero_point : float, AB mag
        core : float, arcsec
            Radius of the flux-conserving core (:meth:`core_cap`); 0 = exact profile.

        Returns
        -------
        array of the shape of x, e-/s/arcsec^2
        """
        return SersicPack.from_sources([self], zero_point, truncation=0.0,
                                       core=core).intensity(x, y)

    def core_cap(self, core, zero_point=ZERO_POINT):
        """Coefficients of the flux-conserving core: ``I = cap0 + cap1 (1 - R^2/core^2)`` for
        R < core, with ``cap0 = I(core)`` (continuous at the core) and
        ``cap1 = 2 (F_core / (pi q core^2) - cap0)``, ``F_core = F P(2n, b_n (core/R_e)^(1/n))``
        the flux of the exact profile inside the core (so the total flux is unchanged).

        Parameters
        ----------
        core : float, arcsec (>= 0)
        zero_point : float, AB mag

        Returns
        -------
        cap0, cap1 : float, e-/s/arcsec^2 (0, 0 for core = 0)
        """
        rc = _core(core, "Sersic.core_cap")
        if rc == 0.0:
            return 0.0, 0.0
        ie = self.I_e(zero_point)
        w = (rc / self.r_eff) ** (1.0 / self.n)
        cap0 = ie * math.exp(-self._b * (w - 1.0))
        f_core = self.total_flux(zero_point) * special.gammainc(2.0 * self.n, self._b * w)
        cap1 = 2.0 * (f_core / (math.pi * self.q * rc * rc) - cap0)
        return cap0, max(cap1, 0.0)

    def core_flux_fraction(self, core):
        """Fraction of the flux inside the core ellipse R < core: ``P(2n, b_n (core/R_e)^(1/n))``.

        Parameters
        ----------
        core : float, arcsec (>= 0)
        """
        return self.flux_fraction_within(_core(core, "Sersic.core_flux_fraction"))

    def flux_fraction_within(self, radius):
        """Fraction of the total flux inside the ellipse of semi-major axis ``radius``:
        ``P(2n, b_n (radius/R_e)^(1/n))`` (regularised lower incomplete gamma).

        Parameters
        ----------
        radius : float or array, arcsec (>= 0)
        """
        r = np.asarray(radius, dtype=float)
        if np.any(~(r >= 0)):
            raise ValueError(f"Sersic: radius must be >= 0 arcsec, got {radius}")
        out = special.gammainc(2.0 * self.n, self._b * (r / self.r_eff) ** (1.0 / self.n))
        return float(out) if out.ndim == 0 else out

    # -- truncation -----------------------------------------------------------------------
    def truncation_radius(self, truncation=DEFAULT_TRUNCATION):
        """Semi-major axis (arcsec) of the ellipse where ``I = truncation * I_e``:
        ``R_t = R_e (1 + ln(1/truncation)/b_n)^n`` (inf for truncation = 0).

        Parameters
        ----------
        truncation : float in [0, 1)
            Fraction of I_e below which the kernels drop the light.
        """
        t = _truncation(truncation, "Sersic.truncation_radius")
        if t == 0.0:
            return math.inf
        return self.r_eff * (1.0 + math.log(1.0 / t) / self._b) ** self.n

    def truncated_flux_fraction(self, truncation=DEFAULT_TRUNCATION):
        """Fraction of the total flux outside the truncation radius (lost by the kernels):
        ``Q(2n, b_n + ln(1/truncation))`` (regularised upper incomplete gamma).

        Parameters
        ----------
        truncation : float in [0, 1)
        """
        t = _truncation(truncation, "Sersic.truncated_flux_fraction")
        if t == 0.0:
            return 0.0
        return float(special.gammaincc(2.0 * self.n, self._b + math.log(1.0 / t)))


#: the fields of a pack proportional to the sources' flux
_SCALED = ("amp", "cap0", "cap1", "i_e")


@dataclass(frozen=True, eq=False)
class SersicPack:
    """Many Sérsic sources as one struct of arrays (one entry per source), the kernels' input.

    Build with :meth:`from_sources`. Fields (1-D float64, read-only), in the kernels' order
    :data:`curling.kernels.sersic.PACK_FIELDS`:

    ``x0, y0`` (arcsec), ``cos_p, sin_p`` (of phi), ``inv_q`` (1/q), ``inv_re2`` (1/R_e^2,
    arcsec^-2), ``c`` (1/(2n)), ``b`` (b_n), ``amp`` (I_e e^(b_n), e-/s/arcsec^2), ``u_trunc``
    (``(R_t/R_e)^2``, inf when not truncated); plus ``z`` (redshifts), ``i_e`` (I_e,
    e-/s/arcsec^2), ``zero_point`` and ``truncation``.
    """

    x0: np.ndarray
    y0: np.ndarray
    cos_p: np.ndarray
    sin_p: np.ndarray
    inv_q: np.ndarray
    inv_re2: np.ndarray
    c: np.ndarray
    b: np.ndarray
    amp: np.ndarray
    u_trunc: np.ndarray
    u_core: np.ndarray
    cap0: np.ndarray
    cap1: np.ndarray
    z: np.ndarray
    i_e: np.ndarray
    zero_point: float = ZERO_POINT
    truncation: float = DEFAULT_TRUNCATION
    core: float = 0.0
    sources: tuple = ()

    @classmethod
    def from_sources(cls, sources, zero_point=ZERO_POINT, truncation=DEFAULT_TRUNCATION,
                     core=0.0):
        """Pack Sérsic sources.

        Parameters
        ----------
        sources : Sersic or iterable of Sersic
        zero_point : float, AB mag
            Magnitude of 1 e-/s.
        truncation : float in [0, 1)
            The kernels give no light where ``I < truncation * I_e`` (elliptical radius beyond
            :meth:`Sersic.truncation_radius`); 0 evaluates every sample (brute force).
        core : float, arcsec (>= 0)
            Semi-major axis of the flux-conserving core (see :meth:`Sersic.core_cap`): inside the
            ellipse R < core the cusp is replaced by a paraboloid cap holding the same flux.
            0 (default) keeps the exact profile.
        """
        if isinstance(sources, Sersic):
            sources = [sources]
        if not isinstance(sources, Iterable):
            raise TypeError(f"sources must be a Sersic or an iterable of Sersic, got "
                            f"{type(sources).__name__}")
        srcs = tuple(sources)
        for s in srcs:
            if not isinstance(s, Sersic):
                raise TypeError(f"sources must be curling.Sersic objects, got {type(s).__name__}")
        zp = _real("zero_point", zero_point, "SersicPack")
        t = _truncation(truncation, "SersicPack")
        rc = _core(core, "SersicPack")
        cols = {k: [] for k in _ks.PACK_FIELDS + ("z", "i_e")}
        for s in srcs:
            ph = math.radians(s.phi)
            ie = s.I_e(zp)
            cols["x0"].append(s.x)
            cols["y0"].append(s.y)
            cols["cos_p"].append(math.cos(ph))
            cols["sin_p"].append(math.sin(ph))
            cols["inv_q"].append(1.0 / s.q)
            cols["inv_re2"].append(1.0 / s.r_eff ** 2)
            cols["c"].append(0.5 / s.n)
            cols["b"].append(s.b_n)
            cols["amp"].append(ie * math.exp(s.b_n))
            cols["u_trunc"].append((s.truncation_radius(t) / s.r_eff) ** 2 if t > 0 else math.inf)
            c0, c1 = s.core_cap(rc, zp)
            cols["u_core"].append((rc / s.r_eff) ** 2)
            cols["cap0"].append(c0)
            cols["cap1"].append(c1)
            cols["z"].append(s.z)
            cols["i_e"].append(ie)
        arrs = {}
        for k, v in cols.items():
            a = np.ascontiguousarray(np.array(v, dtype=np.float64))
            a.setflags(write=False)
            arrs[k] = a
        return cls(**arrs, zero_point=zp, truncation=t, core=rc, sources=srcs)

    @classmethod
    def stack(cls, packs, scale=None):
        """One pack holding the sources of ``packs`` in order, the light of ``packs[k]``
        multiplied by ``scale[k]`` (the profile fields ``amp``, ``cap0``, ``cap1`` and ``i_e``
        scaled; the ``sources`` kept as given).

        Parameters
        ----------
        packs : sequence of SersicPack
            With the same zero point, truncation and core.
        scale : 1-D array (len(packs),), optional
            Flux factors (> 0; default 1).

        Returns
        -------
        SersicPack
        """
        packs = list(packs)
        if not packs or not all(isinstance(q, SersicPack) for q in packs):
            raise TypeError("SersicPack.stack: packs must be a non-empty sequence of SersicPack")
        first = packs[0]
        for q in packs[1:]:
            if (q.zero_point, q.truncation, q.core) != (first.zero_point, first.truncation,
                                                        first.core):
                raise ValueError("SersicPack.stack: the packs must share zero_point, truncation "
                                 "and core")
        f = np.ones(len(packs)) if scale is None else np.asarray(scale, dtype=float)
        if f.shape != (len(packs),) or not np.all(np.isfinite(f) & (f > 0)):
            raise ValueError(f"SersicPack.stack: scale must be {len(packs)} finite numbers > 0, "
                             f"got {scale!r}")
        arrs = {}
        for k in _ks.PACK_FIELDS + ("z", "i_e"):
            parts = [getattr(q, k) * (f[j] if k in _SCALED else 1.0) for j, q in enumerate(packs)]
            a = np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)
            a.setflags(write=False)
            arrs[k] = a
        return cls(**arrs, zero_point=first.zero_point, truncation=first.truncation,
                   core=first.core, sources=tuple(s for q in packs for s in q.sources))

    def __len__(self):
        return int(self.x0.size)

    def __repr__(self):
        return (f"SersicPack({len(self)} sources, z={self.z.tolist()}, zero_point={self.zero_point},"
                f" truncation={self.truncation:g}, core={self.core:g}\")")

    def kernel_args(self):
        """The arrays in the kernels' order (:data:`curling.kernels.sersic.PACK_FIELDS`)."""
        return tuple(getattr(self, f) for f in _ks.PACK_FIELDS)

    def intensity(self, x, y):
        """Summed surface brightness of the packed sources at source-plane positions (with this
        pack's truncation).

        Parameters
        ----------
        x, y : float or array (same shape), arcsec

        Returns
        -------
        array of the shape of x, e-/s/arcsec^2
        """
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        if xa.shape != ya.shape:
            raise ValueError(f"x and y must have the same shape, got {xa.shape} and {ya.shape}")
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
            raise ValueError("x and y must be finite (arcsec)")
        xf = np.ascontiguousarray(xa.ravel())
        yf = np.ascontiguousarray(ya.ravel())
        out = np.zeros_like(xf)
        if len(self):
            _ks.intensity_sersic(xf, yf, *self.kernel_args(), out)
        return out.reshape(xa.shape)

    def total_flux(self):
        """Total flux of each source, e-/s (array)."""
        return np.array([s.total_flux(self.zero_point) for s in self.sources])

    def radial_tables(self, n_table=4096):
        """Monotone tables of each source's (cored, truncated) profile against the elliptical
        radius, the input of the fast render's bounds (:mod:`curling.kernels.fast_render`).

        The profile as the kernels evaluate it, ``I(R)`` (core cap for R < core, Sérsic up to the
        truncation radius R_t, 0 beyond), is non-increasing in the elliptical radius R (the cap
        starts at ``I(core)`` and ``cap1 >= 0``). Nodes ``R_i = R_max (i/N)^2`` (dense near the
        centre). For R in ``[R_i, R_{i+1})``: ``T[i+1] <= I(R) <= T[i]``.

        Parameters
        ----------
        n_table : int
            N (the tables have N + 1 entries).

        Returns
        -------
        r_max : 1-D array (nsrc,), arcsec
            Last node: R_t when truncated, else the radius where I = I_e e^-700 (the kernels' exp
            clamps below that; beyond it every bound uses 0 and the slack ``amp e^-700``).
        table : 2-D array (nsrc, N + 1), e-/s/arcsec^2
            ``I(R_i)``.
        gsup : 2-D array (nsrc, N + 1), e-/s/arcsec^3
            ``sup_{R >= R_i} |dI/dR|`` (closed form: the cap's slope rises to ``2 cap1 / core``;
            beyond the core ``|I'| = I (b/n) (R/R_e)^(1/n) / R`` is unimodal with its peak at
            ``R* = R_e ((1 - n)/b)^n`` for n < 1, decreasing for n >= 1).
        r_trunc : 1-D array (nsrc,), arcsec
            Truncation radius (inf when not truncated).
        """
        N = int(n_table)
        k = len(self)
        r_max = np.empty(k)
        r_trunc = np.empty(k)
        table = np.empty((k, N + 1))
        gsup = np.empty((k, N + 1))
        frac = (np.arange(N + 1) / N) ** 2
        for j, s in enumerate(self.sources):
            n, b, re = s.n, s.b_n, s.r_eff
            rt = s.truncation_radius(self.truncation) if self.truncation > 0 else math.inf
            rmax = rt if math.isfinite(rt) else re * (1.0 + 700.0 / b) ** n
            rc = self.core
            amp = float(self.amp[j])
            c0, c1 = float(self.cap0[j]), float(self.cap1[j])
            R = rmax * frac
            with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
                ser = amp * np.exp(-b * (R / re) ** (1.0 / n))
                core = c0 + c1 * (1.0 - (R / rc) ** 2) if rc > 0 else ser
                T = np.where(R < rc, core, ser)

                def g(r):
                    r = np.asarray(r, dtype=float)
                    v = amp * np.exp(-b * (r / re) ** (1.0 / n)) * (b / n) * (r / re) ** (1.0 / n) / r
                    # at R = 0: |I'(0)| = 0 for n < 1, amp b / R_e for n = 1, inf for n > 1
                    return np.where(r > 0, v, 0.0 if n < 1.0 else (amp * b / re if n == 1.0
                                                                   else math.inf))
            peak = re * ((1.0 - n) / b) ** n if n < 1.0 else 0.0
            lo = np.maximum(R, rc)
            with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
                gs = np.where(lo <= peak, g(peak), g(lo)) if peak > 0 else g(lo)
            if rc > 0:
                gs = np.where(R < rc, np.maximum(gs, 2.0 * c1 / rc), gs)
            r_max[j] = rmax
            r_trunc[j] = rt
            table[j] = T
            gsup[j] = gs
        return r_max, table, gsup, r_trunc
