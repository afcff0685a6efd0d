"""The compiled Fermat potentials of the time-delay likelihood (all-dPIE models).

For each point source (family) the model source is the barycentre of its observed images mapped
to the source plane (as in :mod:`curling.kernels.image_plane`); the Fermat potential of an image
at ``theta`` is

    tau(theta) = |theta - beta_bar|^2 / 2 - f psi(theta)      (arcsec^2, f = D_ls/D_s)

(Refsdal 1964; Schneider, Ehlers & Falco 1992), with ``psi`` the potential at ``D_ls/D_s = 1``.

The predicted images move from call to call, so the potential of the fixed lenses cannot be
cached at them. The fixed lenses are split once (``curling.likelihoods.time_delay``): those
near an observed image are evaluated exactly at every call; for the far ones the potential is
the third-order Taylor expansion (value, gradient, Hessian and third derivatives cached) about
the nearest of a square grid of centres around the observed image (spacing ``step``), for the
predicted images that fall on the grid (at the others they are evaluated exactly too). One
compiled call, no thread launch; the loop order is fixed, so the result does not depend on the
number of threads.
"""
import math

import numpy as np

from ._jit import jit
from .barycentre import family_barycentres
from .cosmology import comoving_los
from .dpie import deflection_dpie_serial, hessian_dpie_serial, potential_dpie_serial

__all__ = ["fermat_dpie", "fermat_chi2_dpie", "delay_chi2_dpie", "taylor_dpie",
           "taylor_grid_dpie", "delay_chi2", "NTAYLOR"]

#: coefficients per point: psi, psi_x, psi_y, psi_xx, psi_xy, psi_yy, psi_xxx, psi_xxy,
#: psi_xyy, psi_yyy
NTAYLOR = 10


@jit
def _pot(x, y, r, out):
    potential_dpie_serial(x, y, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], out)


@jit
def _defl(x, y, r, ax, ay):
    deflection_dpie_serial(x, y, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], ax, ay)


@jit
def _hess(x, y, r, hxx, hxy, hyy):
    hessian_dpie_serial(x, y, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], hxx, hxy, hyy)


@jit
def taylor_dpie(x, y, rows, h, out):
    """Third-order Taylor coefficients of the potential of dPIE rows at points.

    Parameters
    ----------
    x, y : float64 (n,), arcsec
    rows : float64 (8, m)
        dPIE struct of arrays (:mod:`curling.kernels.dpie`), D_ls/D_s = 1.
    h : float, arcsec
        Step of the central differences of the analytic Hessian that give the third
        derivatives (error ~ h^2 psi^(5) / 6).
    out : float64 (n, NTAYLOR)
        Output: psi (arcsec^2), its gradient (arcsec), Hessian (-) and third derivatives
        (1/arcsec), in the order of :data:`NTAYLOR`.
    """
    n = x.size
    p = np.zeros(n)
    ax = np.zeros(n)
    ay = np.zeros(n)
    hxx = np.zeros(n)
    hxy = np.zeros(n)
    hyy = np.zeros(n)
    _pot(x, y, rows, p)
    _defl(x, y, rows, ax, ay)
    _hess(x, y, rows, hxx, hxy, hyy)
    d = np.zeros((4, 3, n))  # x+h, x-h, y+h, y-h: the Hessian there
    _hess(x + h, y, rows, d[0, 0], d[0, 1], d[0, 2])
    _hess(x - h, y, rows, d[1, 0], d[1, 1], d[1, 2])
    _hess(x, y + h, rows, d[2, 0], d[2, 1], d[2, 2])
    _hess(x, y - h, rows, d[3, 0], d[3, 1], d[3, 2])
    for i in range(n):
        out[i, 0] = p[i]
        out[i, 1] = ax[i]
        out[i, 2] = ay[i]
        out[i, 3] = hxx[i]
        out[i, 4] = hxy[i]
        out[i, 5] = hyy[i]
        # symmetric third derivatives, each the mean of its two difference quotients
        out[i, 6] = (d[0, 0, i] - d[1, 0, i]) / (2.0 * h)
        out[i, 7] = 0.5 * ((d[2, 0, i] - d[3, 0, i]) + (d[0, 1, i] - d[1, 1, i])) / (2.0 * h)
        out[i, 8] = 0.5 * ((d[0, 2, i] - d[1, 2, i]) + (d[2, 1, i] - d[3, 1, i])) / (2.0 * h)
        out[i, 9] = (d[2, 2, i] - d[3, 2, i]) / (2.0 * h)


@jit
def taylor_grid_dpie(x, y, rows, step, half, h, out):
    """Third-order Taylor coefficients of dPIE rows on a square grid of centres about points.

    Parameters
    ----------
    x, y : float64 (n,), arcsec
        The points (the observed images).
    rows : float64 (8, m)
        dPIE struct of arrays (:mod:`curling.kernels.dpie`), D_ls/D_s = 1.
    step : float, arcsec
        Spacing of the centres.
    half : int
        Centres at ``(x + (i - half) step, y + (j - half) step)``, ``i, j = 0..2 half``.
    h : float, arcsec
        Difference step of the third derivatives (:func:`taylor_dpie`).
    out : float64 (n, 2 half + 1, 2 half + 1, NTAYLOR)
        Output: the coefficients at each centre (``out[k, i, j]``).
    """
    m = 2 * half + 1
    n = x.size
    cx = np.empty(n * m * m)
    cy = np.empty(n * m * m)
    for k in range(n):
        for i in range(m):
            for j in range(m):
                q = (k * m + i) * m + j
                cx[q] = x[k] + (i - half) * step
                cy[q] = y[k] + (j - half) * step
    co = np.zeros((n * m * m, NTAYLOR))
    taylor_dpie(cx, cy, rows, h, co)
    for k in range(n):
        for i in range(m):
            for j in range(m):
                out[k, i, j] = co[(k * m + i) * m + j]


@jit
def fermat_dpie(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows,
                near_rows, free_rows, tau):
    """Fermat potentials of point images for an all-dPIE model (one compiled call).

    Parameters
    ----------
    xo, yo : float64 (n,), arcsec
        Observed images (they define the model source ``beta_bar`` of each family).
    ax0, ay0 : float64 (n,), arcsec
        Deflection of all fixed lenses at the observed images (D_ls/D_s = 1).
    xp, yp : float64 (n,), arcsec
        Where the Fermat potential is evaluated (the predicted images, or the observed ones).
    fam : int64 (n,)
        Family index of each image (0..nfam-1); ``f_fam`` (float64, nfam) its D_ls/D_s.
    taylor : float64 (n, 2 half + 1, 2 half + 1, NTAYLOR)
        Taylor coefficients of the far fixed lenses on the grid of centres about each observed
        image (:func:`taylor_grid_dpie`).
    step : float, arcsec
        Spacing of the centres; the nearest centre to ``(xp, yp)`` is used when it is on the
        grid, otherwise the far rows are evaluated exactly there (``step = 0``: everywhere).
    far_rows, near_rows, free_rows : float64 (8, m)
        dPIE struct of arrays (:mod:`curling.kernels.dpie`) of the far fixed, near fixed and
        free lenses; the free ones also give the free deflection at the observed images.
    tau : float64 (n,), arcsec^2
        Output: the Fermat potentials.

    Returns
    -------
    int : the number of images at which the far rows were evaluated exactly.
    """
    n = xo.size
    return _fermat_into(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows,
                        near_rows, free_rows, tau, np.empty(n), np.empty(n), np.empty(n))


@jit
def _fermat_into(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows, near_rows,
                 free_rows, tau, ax, ay, psi):
    """:func:`fermat_dpie` with its work arrays ``ax``, ``ay``, ``psi`` (float64 (n,)) given."""
    n = xo.size
    ax[:] = ax0
    ay[:] = ay0
    _defl(xo, yo, free_rows, ax, ay)
    bbx, bby = family_barycentres(xo, yo, ax, ay, fam, f_fam, nfam)
    psi[:] = 0.0
    half = (taylor.shape[1] - 1) // 2
    nexact = 0
    for i in range(n):
        gi = -1
        gj = -1
        if step > 0.0:
            gi = int(math.floor((xp[i] - xo[i]) / step + 0.5)) + half
            gj = int(math.floor((yp[i] - yo[i]) / step + 0.5)) + half
        if 0 <= gi <= 2 * half and 0 <= gj <= 2 * half:
            dx = xp[i] - (xo[i] + (gi - half) * step)
            dy = yp[i] - (yo[i] + (gj - half) * step)
            c = taylor[i, gi, gj]
            psi[i] = (c[0] + c[1] * dx + c[2] * dy
                      + 0.5 * (c[3] * dx * dx + 2.0 * c[4] * dx * dy + c[5] * dy * dy)
                      + (c[6] * dx * dx * dx + 3.0 * c[7] * dx * dx * dy
                         + 3.0 * c[8] * dx * dy * dy + c[9] * dy * dy * dy) / 6.0)
        else:
            _pot(xp[i:i + 1], yp[i:i + 1], far_rows, psi[i:i + 1])
            nexact += 1
    _pot(xp, yp, near_rows, psi)
    _pot(xp, yp, free_rows, psi)
    for i in range(n):
        k = fam[i]
        dx = xp[i] - bbx[k]
        dy = yp[i] - bby[k]
        tau[i] = 0.5 * (dx * dx + dy * dy) - f_fam[k] * psi[i]
    return nexact


@jit
def delay_chi2(tau, idx, ref, rec, scale, obs, inv_s):
    """chi2 of measured delays: ``sum ((scale[rec] (tau[idx] - tau[ref]) - obs) inv_s)^2``.

    Parameters
    ----------
    tau : float64 (n,), arcsec^2
        Fermat potentials of the images.
    idx, ref, rec : int64 (m,)
        Per measured delay: the image, its reference image and its record (point source).
    scale : float64 (nrec,), days / arcsec^2
        ``D_dt / c`` per record, in days per arcsec^2.
    obs, inv_s : float64 (m,)
        Measured delays (days) and the inverses of their errors (1/days).
    """
    c2 = 0.0
    for j in range(idx.size):
        r = (scale[rec[j]] * (tau[idx[j]] - tau[ref[j]]) - obs[j]) * inv_s[j]
        c2 += r * r
    return c2


@jit
def _fam_delay_chi2(tau, days, f_fam, fam, idx, ref, obs, inv_s):
    """chi2 of the delays ``days / f_fam[family] * (tau[idx] - tau[ref])`` against ``obs`` (days),
    ``inv_s`` = 1 / sigma (1/days), summed in order."""
    c2 = 0.0
    for j in range(idx.size):
        k = fam[idx[j]]
        r = (days / f_fam[k] * (tau[idx[j]] - tau[ref[j]]) - obs[j]) * inv_s[j]
        c2 += r * r
    return c2


@jit
def fermat_chi2_dpie(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows,
                     near_rows, free_rows, tau, days, idx, ref, obs, inv_s):
    """:func:`fermat_dpie` then :func:`delay_chi2` in one call (one point source per family).

    ``days`` is ``(1 + z_l) D_l`` in Mpc times days per (Mpc arcsec^2), so that family ``k``
    has ``D_dt / c = days / f_fam[k]`` in days per arcsec^2; ``idx``, ``ref`` (int64, m) are the
    measured images and their references, ``obs``, ``inv_s`` (float64, m) the measured delays
    (days) and the inverses of their errors. Returns chi2.
    """
    fermat_dpie(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows, near_rows,
                free_rows, tau)
    return _fam_delay_chi2(tau, days, f_fam, fam, idx, ref, obs, inv_s)


@jit
def delay_chi2_dpie(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows,
                    near_rows, free_rows, work, k_days, z_l, h0, om, w, dl_h0, cosmo_free, c_km_s,
                    idx, ref, obs, inv_s):
    """:func:`fermat_chi2_dpie` with ``D_l`` computed inside and preallocated work arrays (one
    compiled call of the time-delay likelihood, no allocation of its own).

    ``work`` : float64 (4, n), the Fermat potentials are left in ``work[0]``. ``D_l`` (Mpc) is
    ``dl_h0 / h0`` (``dl_h0``: D_l times H0 of the fiducial cosmology, Mpc km/s/Mpc) when
    ``cosmo_free`` is False, else ``c / H0 chi(0, z_l) / (1 + z_l)`` in a flat wCDM cosmology
    (``om``, ``w``; :func:`curling.kernels.cosmology.comoving_los`, ``c_km_s`` in km/s); then
    ``days = k_days D_l`` (``k_days`` = ``(1 + z_l)`` days per (Mpc arcsec^2)). The other
    arguments are those of :func:`fermat_chi2_dpie`. Returns chi2.
    """
    if cosmo_free:
        d_l = c_km_s / h0 * comoving_los(0.0, z_l, om, 1.0 - om, w, 0.0) / (1.0 + z_l)
    else:
        d_l = dl_h0 / h0
    days = k_days * d_l
    tau = work[0]
    _fermat_into(xo, yo, ax0, ay0, xp, yp, fam, nfam, f_fam, taylor, step, far_rows, near_rows,
                 free_rows, tau, work[1], work[2], work[3])
    return _fam_delay_chi2(tau, days, f_fam, fam, idx, ref, obs, inv_s)
