"""The space a sampler moves in: :class:`Reparametrisation` (re-exported by
:mod:`curling.parameters`, where it is documented).

A density ``p(x)`` in the parameters is ``p(x(y)) |dx/dy|`` in the sampler's coordinates ``y``;
the transforms here are one-to-one on the prior's support, so a sampler of
``log_prob(x(y)) + ln|dx/dy|`` draws from the same posterior.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

#: the transforms of :class:`Reparametrisation`: one-parameter ``y = T(x)`` for a parameter with
#: positive support, and ``"cartesian"``, set on an ellipticity ``<c>.e`` (or a shear
#: ``<c>.gamma``), which samples it with its angle ``<c>.theta`` (degrees) as the Cartesian pair
#: ``(e cos 2 theta, e sin 2 theta)``
REPARAM_KINDS = {"log": "y = ln x", "inverse": "y = 1 / x",
                 "cartesian": "(e, theta) -> (e cos 2 theta, e sin 2 theta), theta in degrees"}
#: the parameters a ``"cartesian"`` transform may be set on (the modulus of a spin-2 quantity
#: whose angle is the component's ``theta``)
CARTESIAN_MODULI = ("e", "gamma")
_LN_DPHI = math.log(math.pi / 90.0)     # d(2 theta [rad]) / d(theta [deg])


def default_reparam(names, ellipticity=False):
    r"""The default sampler-space transforms of the free parameters ``names``.

    Every free truncation radius (``"<component>.r_cut"``) is sampled as ``1 / r_cut``. The
    circular dPIE's projected mass inside a radius R (its convergence, Elíasdóttir et al. 2007,
    App. A, integrated over the disc) is proportional to
    ``sigma^2 s / (s - a) [sqrt(a^2 + R^2) - a - sqrt(s^2 + R^2) + s]`` with ``a = r_core``,
    ``s = r_cut``; for ``R << s`` the cut enters through ``a / s`` and ``R^2 / (2 s)``, first
    order in ``1 / s``. The strong-lensing degeneracy of ``r_cut`` with ``sigma`` and ``r_core``
    (a fixed mass inside the Einstein radius) is therefore nearly linear in ``1 / r_cut``, and
    the ensemble moves, which are invariant under linear maps, follow it (docs/sampling.md).

    With ``ellipticity`` every component whose ellipticity ``<c>.e`` and angle ``<c>.theta`` are
    both free is also sampled as the Cartesian pair ``(e cos 2 theta, e sin 2 theta)`` (kind
    ``"cartesian"`` on ``<c>.e``). It is off by default: with the paper's priors (uniform in
    ``e`` and ``theta``) the density in the pair has a ``1 / e`` cusp at ``e = 0``, and neither
    on the MACS1206-like image-plane fit (``e`` ~ 0.84, ``theta`` known to 0.4 deg: no banana)
    nor on a round lens did it shorten tau (docs/sampling.md).

    Parameters
    ----------
    names : sequence of str
        The free parameter names.
    ellipticity : bool
        Include the Cartesian ellipticities (default False).

    Returns
    -------
    dict
        ``{name: "inverse"}`` for the truncation radii and ``{"<c>.e": "cartesian"}`` for the
        ellipticities (empty when there are none).
    """
    names = list(names)
    out = {n: "inverse" for n in names if n.rpartition(".")[2] == "r_cut"}
    if ellipticity:
        for n in names:
            comp, _, p = n.rpartition(".")
            if comp and p == "e" and f"{comp}.theta" in names:
                out[n] = "cartesian"
    return out


def _partner(name):
    return f"{name.rpartition('.')[0]}.theta"


class Reparametrisation:
    r"""A change of the space a sampler moves in: ``y_j = T_j(x_j)`` for some parameters.

    A density ``p(x)`` in the parameters is ``p(x(y)) |dx/dy|`` in the sampler's space, so a
    sampler of ``log_prob(x(y)) + log_jacobian(y)`` draws from the same posterior; its chain,
    mapped back by :meth:`to_params`, is a chain of the parameters. The transforms
    (:data:`REPARAM_KINDS`):

    - ``"log"``: ``x = e^y``, ``ln|dx/dy| = y``;
    - ``"inverse"``: ``x = 1/y``, ``ln|dx/dy| = -2 ln y``, for ``y > 0`` (``y <= 0`` is outside
      the support);
    - ``"cartesian"``, set on an ellipticity ``<c>.e`` (or a shear ``<c>.gamma``) whose angle
      ``<c>.theta`` (degrees) is free: the two columns hold ``e1 = e cos 2 theta`` and
      ``e2 = e sin 2 theta``; back, ``e = sqrt(e1^2 + e2^2)`` and ``theta`` the angle of
      ``(e1, e2)`` halved, on the branch ``theta_c - 90 < theta <= theta_c + 90`` deg around the
      centre ``theta_c`` of the angle's prior. ``de1 de2 = e de d(2 theta)``, so
      ``ln|dx/dy| = -ln e - ln(pi / 90)`` (theta in degrees); ``e = 0`` (no angle) is outside
      the support. The angle's prior must span at most 180 deg (one turn of the pair).

    Parameters
    ----------
    names : sequence of str
        The free parameter names, in the order of theta.
    kinds : mapping ``{name: kind}``
        The transformed parameters and their transforms; the others are sampled as they are.
    lower : sequence of float, optional
        Each parameter's lower prior bound (its units): ``"log"`` and ``"inverse"`` need a
        positive lower bound (they are defined for ``x > 0``), ``"cartesian"`` a modulus with a
        lower bound >= 0.
    upper : sequence of float, optional
        Each parameter's upper prior bound (its units): with ``lower``, the prior range of a
        ``"cartesian"`` angle (at most 180 deg; its centre is the branch's centre, else 0).
    """

    def __init__(self, names, kinds, lower=None, upper=None):
        names = tuple(names)
        if not isinstance(kinds, Mapping):
            raise TypeError(f"Reparametrisation: kinds must be a mapping {{name: kind}} with "
                            f"kinds in {sorted(REPARAM_KINDS)}, got {kinds!r}")
        unknown = [k for k in kinds if k not in names]
        if unknown:
            raise ValueError(f"Reparametrisation: no free parameters {unknown}; free: "
                             f"{list(names)}")
        bad = {k: v for k, v in kinds.items() if v not in REPARAM_KINDS}
        if bad:
            raise ValueError(f"Reparametrisation: unknown transforms {bad}; allowed: "
                             f"{sorted(REPARAM_KINDS)}")
        low = None if lower is None else dict(zip(names, np.asarray(lower, dtype=float)))
        high = None if upper is None else dict(zip(names, np.asarray(upper, dtype=float)))
        one = {k: v for k, v in kinds.items() if v != "cartesian"}
        if low is not None:
            neg = {k: float(low[k]) for k in one if not low[k] > 0}
            if neg:
                raise ValueError(f"Reparametrisation: the transforms {sorted(set(one.values()))} "
                                 f"need parameters with a positive lower prior bound; "
                                 f"{neg} (the lower bounds) are not")
        pairs = []
        for k, v in kinds.items():
            if v != "cartesian":
                continue
            comp, _, p = k.rpartition(".")
            t = _partner(k)
            if not comp or p not in CARTESIAN_MODULI:
                raise ValueError(f"Reparametrisation: 'cartesian' is set on an ellipticity "
                                 f"'<component>.e' (or a shear '<component>.gamma'), got {k!r}")
            if t not in names:
                raise ValueError(f"Reparametrisation: 'cartesian' on {k!r} samples it with its "
                                 f"angle {t!r}, which is not free; free: {list(names)}")
            if t in kinds:
                raise ValueError(f"Reparametrisation: {t!r} is sampled with {k!r} ('cartesian') "
                                 f"and cannot have a transform of its own, got {kinds[t]!r}")
            if low is not None and not low[k] >= 0:
                raise ValueError(f"Reparametrisation: 'cartesian' needs a modulus {k!r} with a "
                                 f"lower prior bound >= 0, got {float(low[k])}")
            centre = 0.0
            if low is not None and high is not None:
                lo_t, hi_t = float(low[t]), float(high[t])
                if not (math.isfinite(lo_t) and math.isfinite(hi_t) and hi_t - lo_t <= 180.0):
                    raise ValueError(f"Reparametrisation: 'cartesian' on {k!r} needs the prior "
                                     f"of {t!r} to span at most 180 deg (one turn of "
                                     f"(e cos 2 theta, e sin 2 theta)), got [{lo_t}, {hi_t}]")
                centre = 0.5 * (lo_t + hi_t)
            pairs.append((names.index(k), names.index(t), centre))
        self.names = names
        self.kinds = {n: kinds[n] for n in names if n in kinds}
        self._log = np.array([self.kinds.get(n) == "log" for n in names], dtype=bool)
        self._inv = np.array([self.kinds.get(n) == "inverse" for n in names], dtype=bool)
        self._pairs = tuple(pairs)      # (modulus column, angle column, branch centre deg)

    def __bool__(self):
        return bool(self.kinds)

    def __repr__(self):
        return f"Reparametrisation({self.kinds})"

    def to_sampler(self, x):
        """The sampler's coordinates ``y`` of parameters ``x`` (array (..., ndim))."""
        y = np.array(x, dtype=float)
        y[..., self._log] = np.log(y[..., self._log])
        y[..., self._inv] = 1.0 / y[..., self._inv]
        for i, j, _ in self._pairs:
            e, phi = y[..., i].copy(), np.radians(2.0 * y[..., j])
            y[..., i], y[..., j] = e * np.cos(phi), e * np.sin(phi)
        return y

    def to_params(self, y):
        """The parameters ``x`` of sampler coordinates ``y`` (array (..., ndim)); ``inf``
        where an inverse-transformed ``y <= 0`` (outside the support)."""
        x = np.array(y, dtype=float)
        x[..., self._log] = np.exp(x[..., self._log])
        v = x[..., self._inv]
        with np.errstate(divide="ignore"):
            x[..., self._inv] = np.where(v > 0, 1.0 / v, np.inf)
        for i, j, c in self._pairs:
            e1, e2 = x[..., i].copy(), x[..., j].copy()
            # the angle of (e1, e2) relative to the branch centre, in [-pi, pi)
            d = np.arctan2(e2, e1) - math.radians(2.0 * c)
            d = (d + math.pi) % (2.0 * math.pi) - math.pi
            x[..., i] = np.hypot(e1, e2)
            x[..., j] = c + 0.5 * np.degrees(d)
        return x

    def outside(self, y):
        """Whether each row of ``y`` (..., ndim) is outside the transforms' support."""
        y = np.asarray(y)
        out = np.any(~(y[..., self._inv] > 0), axis=-1)
        for i, j, _ in self._pairs:
            out = out | ~(np.hypot(y[..., i], y[..., j]) > 0)
        return out

    def log_jacobian(self, y):
        """``ln |dx/dy|`` of each row of ``y`` (array (..., ndim)); ``-inf`` outside the
        support."""
        y = np.asarray(y, dtype=float)
        out = np.sum(y[..., self._log], axis=-1)
        v = y[..., self._inv]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = out - 2.0 * np.sum(np.log(np.where(v > 0, v, 0.0)), axis=-1)
            for i, j, _ in self._pairs:
                out = out - np.log(np.hypot(y[..., i], y[..., j])) - _LN_DPHI
        return np.where(self.outside(y), -np.inf, out)
