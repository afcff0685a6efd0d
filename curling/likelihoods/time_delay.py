"""Time-delay likelihood: measured delays between the images of point sources (docs/time_delays.md).

The arrival time of an image at ``theta`` of a source at ``beta`` (Refsdal 1964; Schneider,
Ehlers & Falco 1992) is

    t(theta) = D_dt / c * [ |theta - beta|^2 / 2 - D_ls/D_s psi(theta) ],
    D_dt = (1 + z_l) D_l D_s / D_ls,

with angles in radians and ``psi`` the lensing potential at ``D_ls/D_s = 1``. ``D_dt`` is in Mpc,
so it depends on H0 (``cosmology.h0``, km/s/Mpc) as ``1/H0``; the distance ratio ``D_ls/D_s`` does
not depend on H0 (it is the one the Model computes for every likelihood).

Where the delays are evaluated (``positions``):

* ``"predicted"`` (default, the image-plane variant): at the model's predicted images of the
  point source, the local Newton solves of the ``image_plane`` likelihood
  (:class:`~curling.likelihoods.image_plane.ImagePlane`, started at the observed images) for the
  model source ``beta`` (the barycentre of the observed images mapped to the source plane);
  a model that does not reproduce an image has ``lnL = -inf``. When an ``image_plane``
  likelihood with the same family and solver settings comes *before* this one in the Model, its
  predictions of the call are reused (``State.shared``, :data:`~curling.likelihoods.image_plane.
  PREDICTIONS`) instead of solving again.

  For all-dPIE models the Fermat potentials are one compiled call
  (:func:`curling.kernels.time_delay.fermat_dpie`): the free lenses and the fixed lenses within
  ``exact_radius`` of an observed image are evaluated exactly; the potential of the other fixed
  lenses (e.g. most cluster members) is their third-order Taylor expansion about the nearest
  centre of a grid around the observed image (spacing ``taylor_step``, reaching ``taylor_radius``
  along each axis; coefficients cached in ``setup``), and exact for a predicted image off the
  grid. The distance to the nearest centre is at most ``taylor_step / sqrt(2)`` = 0.35", where
  the remainder (of order psi^(4) d^4 / 24) is < 1e-3 day of delay on the A2744-like and
  MACS0138-like mocks, the cluster halo expanded too (``tests/test_time_delays.py``), against
  measurement errors of days.
* ``"observed"`` (the source-plane variant): at the observed image positions, with ``beta`` the
  same barycentre. Cheaper (no solve), but the Fermat potential is then evaluated where the model
  has no image.

``lnL = -0.5 sum_i (dt_model_i - dt_obs_i)^2 / sigma_i^2 - sum_i ln(sqrt(2 pi) sigma_i)``.

The source position (``source``):

* ``"barycentre"`` (default): ``beta`` is the barycentre ``beta_0`` of the observed images mapped
  to the source plane, the image-plane likelihood's model source; the positional noise of the
  images enters the delays only through it and is not propagated (with an ``image_plane`` term
  over the same family, the positions constrain the mass model and ``beta_0`` together).
* ``"marginal"``: the likelihood of the delays *and* of the observed positions of the point
  images (their ``sigma``), marginalised over the source position ``beta`` with a uniform prior
  (one per arcsec^2), linearised about ``beta_0``. With ``delta = beta - beta_0`` the predicted
  images move by ``A_j^-1 delta`` (``A`` the lens Jacobian at the predicted image, ``f = D_ls/D_s``
  included) and, as the Fermat potential is stationary at an image, the delay ``dt_i = D_dt/c
  (tau_i - tau_ref)`` by ``D_dt/c (theta_ref - theta_i) . delta`` exactly to first order. The
  residuals ``r`` (positions ``theta_obs - theta(beta_0)``, delays ``dt_obs - dt(beta_0)``), their
  Jacobian ``J`` in ``delta`` and weights ``W`` (inverse variances) give, per point source,

      F = J^T W J  (2 x 2),  b = J^T W r,
      lnL = -0.5 (r^T W r - b^T F^-1 b) + ln(2 pi) - 0.5 ln det F - norms,

  the exact Gaussian integral over ``delta`` (docs/time_delays.md, where it is checked against a
  brute-force integral over ``beta`` with exact image solves). For a fit without another term
  on the positions of the point images (e.g. with the pixelated likelihood): combined with an
  ``image_plane`` (or any point-image) term over the same family the positions would be counted
  twice, and the Model refuses it.
"""
from __future__ import annotations

import math

import numpy as np

from .._constants import C_KM_S
from ..data.images import Family, Images
from ..data.time_delays import TimeDelays
from ..kernels.cosmology import comoving_los
from ..kernels.time_delay import NTAYLOR, delay_chi2, delay_chi2_dpie, fermat_dpie, taylor_grid_dpie
from ..mass.model import DAYS_PER_MPC_ARCSEC2
from ..mass.profiles import add_deflection, add_scalar, empty_block
from .base import Likelihood
from .image_plane import PREDICTIONS, ImagePlane

__all__ = ["TimeDelay", "POSITIONS", "SOURCES"]

POSITIONS = ("predicted", "observed")
SOURCES = ("barycentre", "marginal")


class TimeDelay(Likelihood):
    """Gaussian likelihood of measured time delays (days) between point images.

    Parameters
    ----------
    images : curling.Images
        Observed positions; every image named in ``delays`` (and its reference) must be in it, all
        images of one :class:`~curling.data.TimeDelays` in one family (one point source).
    delays : curling.data.TimeDelays or sequence of them
        The measured delays, one record per point source.
    positions : {"predicted", "observed"}
        Where the model delays are evaluated (module docstring).
    tol, maxiter, r_floor : float, int, float
        Settings of the local image-plane solves (``positions="predicted"``), as in
        :class:`~curling.likelihoods.image_plane.ImagePlane`.
    taylor_radius, taylor_step : float, arcsec
        All-dPIE models, ``positions="predicted"``: the potential of the fixed lenses farther
        than ``exact_radius`` from every observed image of the point sources is a third-order
        Taylor expansion about the nearest of a grid of centres (spacing ``taylor_step``,
        default 0.5) that reaches ``taylor_radius`` (default 2) from the observed image along
        each axis; at a predicted image off the grid they are evaluated exactly
        (``taylor_radius=0``: always exact). Module docstring.
    exact_radius : float, arcsec
        Fixed lenses closer than this to an observed image are always evaluated exactly
        (default 5).
    source : {"barycentre", "marginal"}
        The point source's position: the barycentre of the observed images mapped to the source
        plane (default), or marginalised over, the likelihood then including the positions of
        the point images (module docstring; ``"marginal"`` needs ``positions="predicted"`` and
        no other term on the positions of the same family).
    """

    name = "time_delay"

    def __init__(self, images, delays, positions="predicted", tol=1e-10, maxiter=50,
                 r_floor=1e-6, taylor_radius=2.0, taylor_step=0.5, exact_radius=5.0,
                 source="barycentre"):
        if not isinstance(images, Images):
            raise TypeError(f"time_delay: images must be a curling.Images catalogue, got "
                            f"{type(images).__name__}")
        recs = [delays] if isinstance(delays, TimeDelays) else list(delays) \
            if isinstance(delays, (list, tuple)) else None
        if not recs or not all(isinstance(r, TimeDelays) for r in recs):
            raise TypeError(f"time_delay: delays must be a curling.data.TimeDelays or a non-empty "
                            f"list of them, got {delays!r}")
        if positions not in POSITIONS:
            raise ValueError(f"time_delay: positions must be one of {POSITIONS}, got "
                             f"{positions!r}")
        if not isinstance(source, str) or source not in SOURCES:
            raise ValueError(f"time_delay: source must be one of {SOURCES}, got {source!r}")
        if source == "marginal" and positions != "predicted":
            raise ValueError(f"time_delay: source='marginal' moves the predicted images with the "
                             f"source: it needs positions='predicted', got {positions!r}")
        for nm, v in (("taylor_radius", taylor_radius), ("taylor_step", taylor_step),
                      ("exact_radius", exact_radius)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < math.inf:
                raise ValueError(f"time_delay: {nm} must be a number >= 0 (arcsec), got {v!r}")
        if taylor_radius > 0 and not taylor_step > 0:
            raise ValueError(f"time_delay: taylor_step must be > 0 (arcsec) with taylor_radius "
                             f"= {taylor_radius!r} > 0, got {taylor_step!r}")
        self.taylor_radius, self.taylor_step = float(taylor_radius), float(taylor_step)
        self.exact_radius = float(exact_radius)
        where = {i: (f, k) for f in images for k, i in enumerate(f.ids)}
        fams, rows = [], []
        for r in recs:
            for i in (r.reference, *r.ids):
                if i not in where:
                    raise ValueError(f"time_delay: image {i!r} of the delays is not in the "
                                     f"images catalogue (ids {sorted(where)})")
            fam = where[r.reference][0]
            other = [i for i in r.ids if where[i][0] is not fam]
            if other:
                raise ValueError(f"time_delay: images {other} are not in the family "
                                 f"{fam.name!r} of the reference image {r.reference!r}: one "
                                 f"TimeDelays record is one point source")
            if any(f is fam for f in fams):
                raise ValueError(f"time_delay: two delay records for the family {fam.name!r}")
            fams.append(fam)
            rows.append(r)
        self.images = images
        self.delays = tuple(rows)
        self.positions = positions
        self.source = source
        self.nuisance = {}
        #: the point-source families, in the order of the delay records
        self.families = Images([Family(f.name, f.z, f.x, f.y, f.sigma, f.ids) for f in fams])
        self.redshifts = np.array([f.z for f in fams], dtype=float)
        self._solver = ImagePlane(self.families, tol=tol, maxiter=maxiter, r_floor=r_floor)
        start = self._solver.start
        #: per record: flat indices of the reference and of the measured images
        self._ref = np.array([start[k] + where[r.reference][1] for k, r in enumerate(rows)])
        self._idx = [start[k] + np.array([where[i][1] for i in r.ids]) for k, r in enumerate(rows)]
        self._obs = [r.delays for r in rows]
        self._inv_s = [1.0 / r.sigma for r in rows]
        self._norm = float(sum(r.log_norm for r in rows))
        #: the same, flat over all measured delays (for the compiled chi2)
        self._all_idx = np.concatenate(self._idx).astype(np.int64)
        self._all_ref = np.concatenate([np.full(len(r), self._ref[k], dtype=np.int64)
                                        for k, r in enumerate(rows)])
        self._all_rec = np.concatenate([np.full(len(r), k, dtype=np.int64)
                                        for k, r in enumerate(rows)])
        self._all_obs = np.concatenate(self._obs)
        self._all_inv = np.concatenate(self._inv_s)
        s = self._solver
        #: the normalisation of the positions' Gaussians (source="marginal")
        self._pos_norm = 0.5 * float(np.sum(np.log(4.0 * math.pi ** 2 * s.sigma ** 4)))
        self._inv_s2_pos = 1.0 / s.sigma ** 2

    def setup(self, context):
        """Cache the fixed deflection (and potential) at the observed images and the fiducial
        distances; for all-dPIE models split the fixed lenses into near and far ones and cache
        the Taylor coefficients of the far ones (module docstring); with
        ``source="marginal"``, refuse another term of the Model on the positions of the same
        point images (``context.likelihoods``)."""
        if self.source == "marginal":
            self._check_positions_once(getattr(context, "likelihoods", ()))
        self._solver.setup(context)
        fast = context.fast
        self._fast = fast
        cosmo = context.cosmology
        self._zl = float(context.z_lens)
        free = set(context.free_names)
        self._free_om = "cosmology.omega_m" in free
        self._free_w = "cosmology.w" in free
        self._om, self._w, self._h0 = float(cosmo.omega_m), float(cosmo.w), 100.0 * cosmo.h
        #: D_l (Mpc) times H0 of the fiducial cosmology (D_l scales as 1/H0)
        self._dl_h0 = float(cosmo.angular_diameter_distance(self._zl)) * self._h0
        c = self._solver._cache
        self._psi0 = (fast.fixed.potential_unit(c.x, c.y) if fast.fixed is not None
                      else np.zeros_like(c.x))
        self._fam = self._solver.fam
        #: all-dPIE models: the Fermat potentials in one compiled call
        self._compiled = fast.kinds <= {"dpie"}
        if self._compiled:
            rows = fast.fixed_block("dpie")
            if self.positions == "observed" or rows.shape[1] == 0:
                near = np.zeros(rows.shape[1], dtype=bool)  # evaluated where cached: exact
            else:
                dist = np.hypot(rows[0][:, None] - c.x[None, :], rows[1][:, None] - c.y[None, :])
                near = dist.min(axis=1) <= self.exact_radius
            self._far_rows = np.ascontiguousarray(rows[:, ~near])
            self._near_rows = np.ascontiguousarray(rows[:, near])
            if self.positions == "observed":
                # evaluated at the expansion points: the cached potential itself
                self._taylor = np.zeros((c.x.size, 1, 1, NTAYLOR))
                self._taylor[:, 0, 0, 0] = self._psi0
                self._step = 1.0
            else:
                half = int(math.ceil(self.taylor_radius / self.taylor_step - 1e-9)) \
                    if self.taylor_step > 0 else 0
                self._taylor = np.zeros((c.x.size, 2 * half + 1, 2 * half + 1, NTAYLOR))
                self._step = self.taylor_step if self.taylor_radius > 0 else 0.0
                if self._step > 0:
                    taylor_grid_dpie(c.x, c.y, self._far_rows, self._step, half, 1e-3,
                                     self._taylor)
            self._no_rows = empty_block("dpie")
            self._tau = np.empty(c.x.size)
            #: the arguments of the compiled call that do not change from call to call
            self._work = np.empty((4, c.x.size))
            self._k_days = (1.0 + self._zl) * DAYS_PER_MPC_ARCSEC2
            self._nrec = int(self.redshifts.size)
            self._obs_xy = (c.x, c.y)
            self._head = (c.x, c.y, c.ax0, c.ay0)
            self._mid = (self._taylor, self._step, self._far_rows, self._near_rows)
            self._tail = (self._dl_h0, self._free_om or self._free_w, C_KM_S, self._all_idx,
                          self._all_ref, self._all_obs, self._all_inv)
        #: the last index of shared predictions that held our families, and where they are
        self._shared_index = None
        self._shared_take = None

    def _check_positions_once(self, likelihoods):
        """ValueError when another point-image likelihood of the Model fits the observed
        positions of one of our families (they would be counted twice)."""
        mine = {(f.name, f.x.tobytes(), f.y.tobytes()) for f in self.families}
        for lk in likelihoods:
            if lk is self or getattr(lk, "kind", "point") != "point":
                continue
            if isinstance(lk, TimeDelay):
                if lk.source != "marginal":
                    continue  # no positional term
                cat = lk.families
            else:
                cat = getattr(lk, "images", None)
            if not isinstance(cat, Images):
                continue
            both = sorted(f.name for f in cat if (f.name, f.x.tobytes(), f.y.tobytes()) in mine)
            if both:
                raise ValueError(
                    f"time_delay: source='marginal' includes the positions of the point images of "
                    f"the families {both}, which the likelihood {getattr(lk, 'name', lk)!r} of "
                    f"the same Model fits too: they would be counted twice. Use "
                    f"source='barycentre' with a point-image likelihood, or leave the families "
                    f"out of it (docs/time_delays.md)")

    def _shared(self, state):
        """The predicted images of our families left in ``state.shared`` by an image-plane
        likelihood of this call (:data:`~curling.likelihoods.image_plane.PREDICTIONS`), or
        None."""
        for index, xp, yp in state.shared.get(PREDICTIONS, ()):
            if index is not self._shared_index:
                keys = self._solver._solve_keys
                if not all(k in index for k in keys):
                    continue
                self._shared_index = index
                take = np.concatenate([np.arange(index[k].start, index[k].stop) for k in keys])
                contiguous = take.size and np.array_equal(take, np.arange(take[0], take[-1] + 1))
                self._shared_take = slice(int(take[0]), int(take[-1]) + 1) if contiguous \
                    else take
            return xp[self._shared_take], yp[self._shared_take]
        return None

    def _points(self, state):
        """The predicted images (arcsec), shared or solved; None when one is not reproduced."""
        got = self._shared(state) if self.source != "marginal" else None
        # (shared predictions are all finite)
        if got is None:
            got = self._solver.predict(state)
            if np.isnan(got[0]).any():
                return None
        return got

    # -- the model --------------------------------------------------------------------------
    def _d_l(self, params):
        """D_l in Mpc at the sampled cosmology."""
        h0 = params.get("cosmology.h0", self._h0)
        if self._free_om or self._free_w:
            om = params.get("cosmology.omega_m", self._om)
            w = params.get("cosmology.w", self._w)
            chi = comoving_los(0.0, self._zl, om, 1.0 - om, w, 0.0)
            return C_KM_S / h0 * chi / (1.0 + self._zl)
        return self._dl_h0 / h0

    def _fermat(self, state, points=None):
        """Fermat potentials (arcsec^2) at the evaluation points (``points``: the predicted
        images, when already solved), or None (no counterpart)."""
        packs = state.packs
        if self._compiled:
            c = self._solver._cache
            if self.positions == "observed":
                x, y = c.x, c.y
            else:
                got = self._points(state) if points is None else points
                if got is None:
                    return None
                x, y = got
            free = packs.get("dpie")
            fermat_dpie(c.x, c.y, c.ax0, c.ay0, x, y, self._fam, self.redshifts.size,
                        state.dls_ds, self._taylor, self._step, self._far_rows,
                        self._near_rows, self._no_rows if free is None else free.block,
                        self._tau)
            return self._tau
        f = state.dls_ds[self._fam]
        if self.positions == "observed":
            c = self._solver._cache
            x, y = c.x, c.y
            ax, ay = c.deflection_unit(packs)
            psi = self._psi0.copy()
            add_scalar(packs, x, y, "potential", psi)
        else:
            got = self._points(state) if points is None else points
            if got is None:
                return None
            x, y = got
            fast = self._fast
            if fast.fixed is not None:
                ax, ay = fast.fixed.deflection_unit(x, y)
                psi = fast.fixed.potential_unit(x, y)
            else:
                ax, ay, psi = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
            add_deflection(packs, x, y, ax, ay)
            add_scalar(packs, x, y, "potential", psi)
        bx = x - f * ax
        by = y - f * ay
        n = np.bincount(self._fam, minlength=self.redshifts.size)
        bbx = (np.bincount(self._fam, bx, minlength=self.redshifts.size) / n)[self._fam]
        bby = (np.bincount(self._fam, by, minlength=self.redshifts.size) / n)[self._fam]
        return 0.5 * ((x - bbx) ** 2 + (y - bby) ** 2) - f * psi

    def predict(self, state):
        """Model delays (days) per record, in the order of its ``ids``; None when an image is
        not reproduced (``positions="predicted"``)."""
        tau = self._fermat(state)
        if tau is None:
            return None
        d_l = self._d_l(state.params)
        out = []
        for k in range(len(self.delays)):
            d_dt = (1.0 + self._zl) * d_l / state.dls_ds[k]
            out.append(d_dt * DAYS_PER_MPC_ARCSEC2 * (tau[self._idx[k]] - tau[self._ref[k]]))
        return out

    def log_likelihood(self, state):
        """Gaussian log-likelihood of the delays (``-inf`` when an image is not reproduced);
        with ``source="marginal"`` of the delays and the positions, marginalised over the
        source position (module docstring)."""
        if self.source == "marginal":
            return self._log_marginal(state)[0]
        if self._compiled:
            if self.positions == "observed":
                x, y = self._obs_xy
            else:
                got = self._points(state)
                if got is None:
                    return -math.inf
                x, y = got
            free = state.packs.get("dpie")
            p = state.params
            # one compiled call, D_l inside it; the constant arguments bound in setup
            chi2 = delay_chi2_dpie(*self._head, x, y, self._fam, self._nrec, state.dls_ds,
                                   *self._mid, self._no_rows if free is None else free.block,
                                   self._work, self._k_days, self._zl,
                                   p.get("cosmology.h0", self._h0),
                                   p.get("cosmology.omega_m", self._om),
                                   p.get("cosmology.w", self._w), *self._tail)
            return -0.5 * chi2 - self._norm
        days = (1.0 + self._zl) * self._d_l(state.params) * DAYS_PER_MPC_ARCSEC2
        tau = self._fermat(state)
        if tau is None:
            return -math.inf
        scale = days / state.dls_ds
        chi2 = delay_chi2(tau, self._all_idx, self._all_ref, self._all_rec, scale, self._all_obs,
                          self._all_inv)
        return -0.5 * chi2 - self._norm

    def _log_marginal(self, state):
        """``(lnL, delta)``: the log-likelihood of the delays and positions marginalised over
        the source (``source="marginal"``, module docstring) and the most probable offsets
        ``delta`` (arcsec, (nrec, 2)) of the sources from the barycentres."""
        got = self._points(state)
        if got is None:
            return -math.inf, None
        x, y = got
        tau = self._fermat(state, got)
        s = self._solver
        hxx, hxy, hyy = state.fast.hessian_unit(np.ascontiguousarray(x), np.ascontiguousarray(y),
                                                state.packs)
        days = (1.0 + self._zl) * self._d_l(state.params) * DAYS_PER_MPC_ARCSEC2
        f = state.dls_ds[self._fam]
        a11, a22, a12 = 1.0 - f * hxx, 1.0 - f * hyy, -f * hxy
        det = a11 * a22 - a12 * a12
        # M = A^-1 (symmetric): how the predicted images move with the source
        m11, m22, m12 = a22 / det, a11 / det, -a12 / det
        w = self._inv_s2_pos
        rx, ry = s.x - x, s.y - y
        nrec = len(self.delays)
        ln = 0.0
        delta = np.empty((nrec, 2))
        for k in range(nrec):
            sel = slice(s.start[k], s.start[k + 1])
            wk, p11, p22, p12 = w[sel], m11[sel], m22[sel], m12[sel]
            qx, qy = rx[sel], ry[sel]
            f11 = float(np.sum(wk * (p11 * p11 + p12 * p12)))
            f22 = float(np.sum(wk * (p12 * p12 + p22 * p22)))
            f12 = float(np.sum(wk * p12 * (p11 + p22)))
            b1 = float(np.sum(wk * (p11 * qx + p12 * qy)))
            b2 = float(np.sum(wk * (p12 * qx + p22 * qy)))
            c2 = float(np.sum(wk * (qx * qx + qy * qy)))
            sc = days / state.dls_ds[k]
            i, r = self._idx[k], self._ref[k]
            gx, gy = sc * (x[r] - x[i]), sc * (y[r] - y[i])
            wt = self._inv_s[k] ** 2
            rt = self._obs[k] - sc * (tau[i] - tau[r])
            f11 += float(np.sum(wt * gx * gx))
            f22 += float(np.sum(wt * gy * gy))
            f12 += float(np.sum(wt * gx * gy))
            b1 += float(np.sum(wt * gx * rt))
            b2 += float(np.sum(wt * gy * rt))
            c2 += float(np.sum(wt * rt * rt))
            dF = f11 * f22 - f12 * f12
            if not (dF > 0 and math.isfinite(dF)):
                return -math.inf, None
            delta[k] = ((f22 * b1 - f12 * b2) / dF, (f11 * b2 - f12 * b1) / dF)
            c2 -= (f22 * b1 * b1 - 2.0 * f12 * b1 * b2 + f11 * b2 * b2) / dF
            ln += -0.5 * c2 + math.log(2.0 * math.pi) - 0.5 * math.log(dF)
        out = ln - self._norm - self._pos_norm
        return (out if math.isfinite(out) else -math.inf), delta

    def source_offsets(self, state):
        """The most probable offsets (arcsec, array (nrec, 2)) of the point sources from the
        barycentres of their images mapped to the source plane, at ``state``
        (``source="marginal"``; None when an image is not reproduced)."""
        if self.source != "marginal":
            raise ValueError(f"time_delay: source_offsets needs source='marginal', this "
                             f"likelihood has source={self.source!r}")
        return self._log_marginal(state)[1]

    #: the prior of H0 (km/s/Mpc) in fits of run directories (:meth:`fit_priors`)
    H0_PRIOR = (40.0, 100.0)

    @classmethod
    def fit_priors(cls, priors, cluster=None):
        """The free parameters of a fit of a run directory with this likelihood (``curling
        fit``, :func:`curling.runs.build_model`): ``priors`` with H0 free (``cosmology.h0``,
        uniform in :attr:`H0_PRIOR` km/s/Mpc) and Omega_m, w fixed at the mock's values, the
        main case of CURLING II (Xie, Shan, Shu, Li et al. 2025).

        Parameters
        ----------
        priors : dict of str to Prior
            The default free parameters (halo1's and the cosmology's).
        cluster : curling.clusters.MockCluster, optional
            Unused (the signature of the hook).

        Returns
        -------
        dict of str to Prior
        """
        from ..parameters import Uniform
        out = {k: v for k, v in priors.items()
               if k not in ("cosmology.omega_m", "cosmology.w")}
        out["cosmology.h0"] = Uniform(*cls.H0_PRIOR)
        return out

    @classmethod
    def fit_options(cls, classes):
        """Default constructor options in a fit of a run directory (``curling fit``,
        :func:`curling.runs.build_model`) with these likelihood classes: ``source="marginal"``
        when no other likelihood of the fit is one of point images (e.g. with the pixelated
        likelihood alone: the positional errors of the point images are then propagated into the
        delays), otherwise none (the image-plane term fits the positions).

        Parameters
        ----------
        classes : list of likelihood classes
            The likelihoods of the fit (this one included).

        Returns
        -------
        dict
        """
        point = [c for c in classes if c is not cls and getattr(c, "kind", "point") == "point"]
        return {} if point else {"source": "marginal"}

    @classmethod
    def for_cluster(cls, cluster, observations=None, **options):
        """The time-delay likelihood of a mock cluster with a lensed supernova.

        Parameters
        ----------
        cluster : curling.clusters.MockCluster
            A cluster with ``time_delays`` (e.g. ``curling.clusters.load("macs0138")``).
        observations : mapping, optional
            ``"images"`` and ``"time_delays"`` replace the cluster's own.
        **options
            Constructor options (they take precedence).

        Returns
        -------
        TimeDelay
        """
        if "images" not in options:
            options["images"] = cls._observed(cluster, observations, "images")
        if "delays" not in options:
            options["delays"] = cls._observed(cluster, observations, "time_delays")
        return cls._build(options)
