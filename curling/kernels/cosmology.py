"""Line-of-sight distances of a w0-wa FLRW universe without radiation (Numba kernels).

Floats and float64 arrays in, floats and arrays out; no curling objects. Distances are in units of
the Hubble distance ``c / H0`` (dimensionless); the public wrapper :mod:`curling.cosmology` multiplies
by ``c / H0`` in Mpc and validates the parameters.

The dimensionless Hubble rate (Linder 2003, PRL 90, 091301, for the CPL dark energy
``w(a) = w0 + wa (1 - a)``; Hogg 1999, astro-ph/9905116, Eqs. 14-16 for the distances) is

    E(z)^2 = om (1+z)^3 + ok (1+z)^2 + ode f_de(z),
    f_de(z) = (1+z)^(3 (1 + w0 + wa)) exp(-3 wa z / (1+z)),     ok = 1 - om - ode,

and the line-of-sight comoving distance is ``chi(z1, z2) = int_{z1}^{z2} dz / E(z)``. In the variable
``x = ln(1+z)`` it reads

    chi = int_{x1}^{x2} dx / sqrt(om e^x + ok + ode exp((1 + 3 (w0 + wa)) x - 3 wa (1 - e^-x))),

whose integrand is smooth and slowly varying from z = 0 to z = 1100 (it tends to ``e^(-x/2) / sqrt(om)``
in the matter era). It is integrated with a composite Gauss-Legendre rule: ``[x1, x2]`` is cut into
``ceil((x2 - x1) / PANEL_WIDTH)`` equal panels of ``GL_ORDER`` nodes each.

Accuracy (``tests/test_cosmology.py`` against astropy; scans against 25-digit mpmath quadrature): the
nearest complex singularities of the integrand, where the matter and dark energy terms cancel, sit
``pi / (3 |w|)`` off the real axis, so panels are narrowed by ``2 / |w|`` when ``|w| > 2``. With 16 nodes
per panel of width <= 1 the relative error is below 1e-13 for 0 <= z1 < z2 <= 1100, 0.01 <= om <= 1,
-5 <= w <= 0.3, |wa| <= 1.5 and |ok| <= 0.1. It grows to ~1e-11 for closed models close to a bounce
(``E(z)^2 / (1+z)^2`` dipping to ~0.1 of its value today).
"""
import math

import numpy as np

from ._jit import ijit, jit

#: Gauss-Legendre nodes per panel.
GL_ORDER = 16
#: Largest panel width in ``x = ln(1+z)`` (dimensionless).
PANEL_WIDTH = 1.0

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(GL_ORDER)
#: Nodes mapped to [0, 1] and weights summing to 1 (frozen into the kernels at compile time).
GL_NODES = np.ascontiguousarray(0.5 * (_GL_NODES + 1.0))
GL_WEIGHTS = np.ascontiguousarray(0.5 * _GL_WEIGHTS)


@ijit
def _e2_reduced(x, om, ok, ode, p, wa):
    """``E(z)^2 / (1+z)^2`` at ``x = ln(1+z)``; ``p = 1 + 3 (w0 + wa)`` (dimensionless)."""
    ex = math.exp(x)
    if wa == 0.0:
        de = math.exp(p * x)
    else:
        de = math.exp(p * x - 3.0 * wa * (1.0 - 1.0 / ex))
    return om * ex + ok + ode * de


@ijit
def _integrand(x, om, ok, ode, p, wa):
    """``(1+z) / E(z)`` at ``x = ln(1+z)``; ``p = 1 + 3 (w0 + wa)`` (dimensionless)."""
    return 1.0 / math.sqrt(_e2_reduced(x, om, ok, ode, p, wa))


@jit
def comoving_los_x(x1, x2, om, ode, w0, wa):
    """Line-of-sight comoving distance between ``x1 = ln(1+z1)`` and ``x2 = ln(1+z2)``.

    Parameters
    ----------
    x1, x2 : float
        Log scale factors ``ln(1+z)`` of the two ends (dimensionless); ``x2 < x1`` gives a negative
        distance.
    om, ode : float
        Matter and dark energy density parameters today (dimensionless); ``ok = 1 - om - ode``.
    w0, wa : float
        CPL dark energy equation of state ``w(a) = w0 + wa (1 - a)`` (dimensionless).

    Returns
    -------
    float
        ``chi(z1, z2)`` in units of ``c / H0``.
    """
    length = x2 - x1
    if length == 0.0:
        return 0.0
    # The integrand's nearest complex singularities sit ~pi / (3 |w|) off the real axis; narrow
    # the panels for strongly phantom dark energy so that each panel keeps the same convergence.
    w_big = max(abs(w0), abs(w0 + wa))
    width = PANEL_WIDTH if w_big <= 2.0 else PANEL_WIDTH * 2.0 / w_big
    n_panels = max(1, int(math.ceil(abs(length) / width)))
    h = length / n_panels
    ok = 1.0 - om - ode
    p = 1.0 + 3.0 * (w0 + wa)
    total = 0.0
    for i in range(n_panels):
        a = x1 + i * h
        s = 0.0
        for k in range(GL_ORDER):
            s += GL_WEIGHTS[k] * _integrand(a + h * GL_NODES[k], om, ok, ode, p, wa)
        total += s
    return total * h


@jit
def comoving_los(z1, z2, om, ode, w0, wa):
    """Line-of-sight comoving distance ``chi(z1, z2) = int_{z1}^{z2} dz / E(z)``.

    Parameters
    ----------
    z1, z2 : float
        Redshifts of the two ends (dimensionless, > -1); ``z2 < z1`` gives a negative distance.
    om, ode, w0, wa : float
        Density parameters and CPL equation of state, as in :func:`comoving_los_x`.

    Returns
    -------
    float
        ``chi(z1, z2)`` in units of ``c / H0``.
    """
    return comoving_los_x(math.log1p(z1), math.log1p(z2), om, ode, w0, wa)


@jit
def transverse(chi, ok):
    """Transverse comoving distance of a line-of-sight comoving distance (Hogg 1999, Eq. 16).

    Parameters
    ----------
    chi : float
        Line-of-sight comoving distance in units of ``c / H0``.
    ok : float
        Curvature density parameter ``1 - om - ode`` (dimensionless).

    Returns
    -------
    float
        ``sinh(sqrt(ok) chi) / sqrt(ok)`` for ``ok > 0``, ``sin(sqrt(-ok) chi) / sqrt(-ok)`` for
        ``ok < 0`` and ``chi`` for ``ok == 0``, in units of ``c / H0``. The sinh/sin forms are
        evaluated with a Taylor series when ``|ok| chi^2 < 1e-3``, so the result is accurate to
        rounding and continuous as ``ok -> 0``.
    """
    y = ok * chi * chi
    if abs(y) < 1e-3:
        # sinh(s chi)/s = chi (1 + y/6 + y^2/120 + y^3/5040 + y^4/362880 + ...), y = ok chi^2;
        # the same series with y < 0 is sin(s chi)/s. Truncation error < 1e-3^5/4e7 ~ 3e-23.
        return chi * (1.0 + y / 6.0 * (1.0 + y / 20.0 * (1.0 + y / 42.0 * (1.0 + y / 72.0))))
    if ok > 0.0:
        s = math.sqrt(ok)
        return math.sinh(s * chi) / s
    s = math.sqrt(-ok)
    return math.sin(s * chi) / s


@jit
def comoving_los_many(z1, z2, om, ode, w0, wa, out):
    """Line-of-sight comoving distances between paired redshifts.

    Parameters
    ----------
    z1, z2 : ndarray of float64, shape (n,)
        Redshifts of the near and far ends (dimensionless).
    om, ode, w0, wa : float
        Density parameters and CPL equation of state, as in :func:`comoving_los_x`.
    out : ndarray of float64, shape (n,)
        Filled with ``chi(z1[i], z2[i])`` in units of ``c / H0``.

    Returns
    -------
    ndarray of float64
        ``out``.
    """
    for i in range(z1.shape[0]):
        out[i] = comoving_los_x(math.log1p(z1[i]), math.log1p(z2[i]), om, ode, w0, wa)
    return out


@jit
def transverse_many(z1, z2, om, ode, w0, wa, out):
    """Transverse comoving distances ``D_M(z1, z2)`` between paired redshifts.

    Parameters
    ----------
    z1, z2 : ndarray of float64, shape (n,)
        Redshifts of the near and far ends (dimensionless).
    om, ode, w0, wa : float
        Density parameters and CPL equation of state, as in :func:`comoving_los_x`.
    out : ndarray of float64, shape (n,)
        Filled with ``S_k(chi(z1[i], z2[i]))`` in units of ``c / H0`` (see :func:`transverse`).

    Returns
    -------
    ndarray of float64
        ``out``.
    """
    ok = 1.0 - om - ode
    for i in range(z1.shape[0]):
        chi = comoving_los_x(math.log1p(z1[i]), math.log1p(z2[i]), om, ode, w0, wa)
        out[i] = transverse(chi, ok)
    return out


@jit
def dls_ds_many(z_l, z_s, om, ode, w0, wa, out):
    """Lensing distance ratios ``D_ls / D_s`` of one lens and several sources.

    ``D_ls / D_s = S_k(chi(z_l, z_s)) / S_k(chi(0, z_s))`` (the ``1 + z_s`` factors cancel); for a flat
    universe this is ``chi_ls / (chi_l + chi_ls) = 1 - chi_l / chi_s`` without the cancellation. The
    sources are visited in increasing redshift and each integral starts where the previous one
    ended, so the cost is that of one integral from 0 to ``max(z_s)``.

    Parameters
    ----------
    z_l : float
        Lens redshift (dimensionless, >= 0).
    z_s : ndarray of float64, shape (n,)
        Source redshifts (dimensionless), in any order; a source at ``z_s <= z_l`` gets 0.
    om, ode, w0, wa : float
        Density parameters and CPL equation of state, as in :func:`comoving_los_x`.
    out : ndarray of float64, shape (n,)
        Filled with the ratios (dimensionless).

    Returns
    -------
    ndarray of float64
        ``out``.
    """
    n = z_s.shape[0]
    ok = 1.0 - om - ode
    x_l = math.log1p(z_l)
    chi_l = comoving_los_x(0.0, x_l, om, ode, w0, wa)
    order = np.argsort(z_s)
    x_prev = x_l
    chi_ls = 0.0
    for j in range(n):
        i = order[j]
        if not z_s[i] > z_l:
            out[i] = 0.0
            continue
        x_s = math.log1p(z_s[i])
        chi_ls += comoving_los_x(x_prev, x_s, om, ode, w0, wa)
        x_prev = x_s
        if ok == 0.0:
            out[i] = chi_ls / (chi_l + chi_ls)
        else:
            out[i] = transverse(chi_ls, ok) / transverse(chi_l + chi_ls, ok)
    return out


@jit
def dls_ds_flat(z_l, z_s, omega_m, w, out):
    """Lensing distance ratios ``D_ls / D_s`` in flat wCDM, the likelihoods' fast path.

    Same as :func:`dls_ds_many` with ``ode = 1 - omega_m`` and ``wa = 0``; no validation.

    Parameters
    ----------
    z_l : float
        Lens redshift (dimensionless, >= 0).
    z_s : ndarray of float64, shape (n,)
        Source redshifts (dimensionless); a source at ``z_s <= z_l`` gets 0.
    omega_m : float
        Matter density parameter today (dimensionless).
    w : float
        Constant dark energy equation of state (dimensionless).
    out : ndarray of float64, shape (n,)
        Filled with the ratios (dimensionless).

    Returns
    -------
    ndarray of float64
        ``out``.
    """
    return dls_ds_many(z_l, z_s, omega_m, 1.0 - omega_m, w, 0.0, out)


@jit
def min_e2_x(x_max, n, om, ode, w0, wa):
    """Smallest ``E(z)^2 / (1+z)^2`` on ``n`` equally spaced points of ``x = ln(1+z)`` in [0, x_max].

    Parameters
    ----------
    x_max : float
        Upper end ``ln(1 + z_max)`` (dimensionless).
    n : int
        Number of points (>= 2).
    om, ode, w0, wa : float
        Density parameters and CPL equation of state, as in :func:`comoving_los_x`.

    Returns
    -------
    float
        The minimum (dimensionless); a value <= 0 means ``E(z)`` is not real somewhere below
        ``z_max`` (a bouncing or recollapsing universe).
    """
    ok = 1.0 - om - ode
    p = 1.0 + 3.0 * (w0 + wa)
    lo = np.inf
    for i in range(n):
        x = x_max * i / (n - 1)
        lo = min(lo, _e2_reduced(x, om, ok, ode, p, wa))
    return lo
