"""The Model: mass model + likelihoods + parameter space (STYLE: ``Model.log_prob(theta)``).

``log_prob(theta) = log_prior(theta) + sum_k log_likelihood_k(theta)`` (the likelihoods are
independent data sets: their log-likelihoods add). A sampled cosmology ``(omega_m, w)`` changes
only the distance ratios ``D_ls/D_s`` (flat stays flat); the kpc -> arcsec conversion of the radii
is fixed by the mass model's fiducial cosmology (docs/conventions.md). A sampled
``cosmology.h0`` (H0 in km/s/Mpc) leaves every distance ratio unchanged: only the time-delay
likelihood, through ``D_dt`` in Mpc, depends on it (docs/time_delays.md).
"""
from __future__ import annotations

import inspect
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import plugins
from ._compiled import CompiledPath
from ._validate import structure_hash
from .cosmology import COSMOLOGY_PARAMS, dls_ds_fast
from .likelihoods.base import ModelContext, State
from .mass.fast import FastMass
from .mass.model import MassModel
from .parameters import ParameterSpace, Prior, paper_priors

__all__ = ["Model", "COSMOLOGY_PARAMS", "InvalidTheta"]


class InvalidTheta(ValueError):
    """Raised by :meth:`Model.mass_at` for a theta where ``Model.log_prob`` is ``-inf`` (outside
    the prior or a profile's domain, e.g. ``r_core >= r_cut``); see :meth:`Model.invalid`."""

#: the sampleable cosmological parameters


def _likelihood_items(likelihoods):
    if isinstance(likelihoods, (str, tuple)) or hasattr(likelihoods, "log_likelihood"):
        likelihoods = [likelihoods]
    if isinstance(likelihoods, Mapping):
        return [(k, v) for k, v in likelihoods.items()]
    out = []
    for item in likelihoods:
        if isinstance(item, tuple):
            if len(item) != 2 or not isinstance(item[1], Mapping):
                raise TypeError(f"a likelihood given as a tuple must be (name, options dict), got "
                                f"{item!r}")
            out.append(item)
        else:
            out.append((item, {}))
    if not out:
        raise ValueError("likelihoods: give at least one likelihood")
    return out


class Model:
    """A lens model ready for sampling.

    Parameters
    ----------
    mass : MassModel
        The mass model; its parameter values are the fixed values of everything not free.
    likelihoods : str, object, (name, options) or a list (or dict name -> options) of these
        Each a registered name (:func:`curling.plugins.available_likelihoods`) with its options,
        a likelihood class or an instance. Their log-likelihoods add.
    free : mapping ``{name: Prior}``, optional
        The free parameters (``"<component>.<param>"``, ``"cosmology.omega_m"``,
        ``"cosmology.w"``, ``"cosmology.h0"``: H0 in km/s/Mpc, which only time delays see,
        ``"family.<id>.z"``) and their priors, in the order of theta (``priors=`` is an alias).
        ``"family.<id>.z"`` is the source redshift of the family ``<id>`` (its name without a
        trailing ``.``) of every likelihood whose redshifts are per family (image plane, source
        plane): its ``D_ls/D_s`` is recomputed at each call (other families keep their cached
        ratios); ``z <= z_lens`` gives ``-inf``. Likelihood nuisance parameters are appended with
        the priors the likelihoods declare unless given here. Without free parameters the Model
        has ``ndim = 0`` and ``log_likelihood(())`` evaluates the model at its given values.

    Notes
    -----
    A free ``cosmology.*`` parameter requires a flat w CDM fiducial cosmology (``omega_k = 0``,
    ``wa = 0``): the distance ratios are then computed by ``dls_ds_fast`` (about 2 microseconds
    for all sources). Parameter values outside a profile's domain (e.g. ``r_core >= r_cut``) give
    ``log_likelihood = -inf``.
    """

    def __init__(self, mass: MassModel, likelihoods: Any,
                 free: Mapping[str, Prior] | None = None, *,
                 priors: Mapping[str, Prior] | None = None) -> None:
        if not isinstance(mass, MassModel):
            raise TypeError(f"mass must be a curling.MassModel, got {type(mass).__name__}")
        if free is not None and priors is not None:
            raise TypeError("give the free parameters once: free= (or its alias priors=)")
        priors = free if free is not None else (priors if priors is not None else {})
        if not isinstance(priors, Mapping):
            raise TypeError(f"priors must be a mapping {{name: Prior}}, got "
                            f"{type(priors).__name__}")
        self.mass = mass
        priors = dict(priors)
        for n in priors:
            comp, _, par = str(n).partition(".")
            if comp == "cosmology":
                if n not in COSMOLOGY_PARAMS:
                    raise ValueError(f"unknown cosmological parameter {n!r}; free cosmology: "
                                     f"{list(COSMOLOGY_PARAMS)}")
            elif comp in mass.names:
                if par not in mass[comp].param_names:
                    raise ValueError(f"unknown parameter {n!r}; {comp} has "
                                     f"{list(mass[comp].param_names)}")
        self.likelihoods = tuple(plugins.get_likelihood(obj, opts)
                                 for obj, opts in _likelihood_items(likelihoods))
        names = [lk.name for lk in self.likelihoods]
        mass_names = [n for n in priors if n.partition(".")[0] in mass.names]
        self.fast = FastMass(mass, mass_names)
        provisional = tuple(priors)
        context = ModelContext(mass, provisional, self.fast, self.likelihoods)
        for lk in self.likelihoods:
            lk.setup(context)
            for k, p in dict(getattr(lk, "nuisance", {}) or {}).items():
                if not isinstance(p, Prior):
                    raise TypeError(f"likelihood {lk.name!r}: the nuisance prior of {k!r} must be "
                                    f"a Prior, got {p!r}")
                priors.setdefault(k, p)
        family_keys = self._family_keys()
        unknown = [n for n in priors if n.partition(".")[0] not in mass.names
                   and n not in COSMOLOGY_PARAMS and n not in family_keys
                   and not any(n in (getattr(lk, "nuisance", {}) or {}) for lk in self.likelihoods)]
        if unknown:
            raise ValueError(f"unknown free parameter(s) {unknown}: names are "
                             f"'<component>.<param>' with components {list(mass.names)}, "
                             f"{list(COSMOLOGY_PARAMS)} or nuisance parameters of the "
                             f"likelihoods {names}")
        self.space = ParameterSpace(priors)
        context.free_names = self.space.names
        # cosmology
        cosmo = mass.cosmology
        self.cosmology_free = tuple(n for n in COSMOLOGY_PARAMS if n in priors)
        if self.cosmology_free and not (cosmo.flat and getattr(cosmo, "wa", 0.0) == 0.0):
            raise ValueError(f"free {list(self.cosmology_free)} need a flat wCDM fiducial "
                             f"cosmology, got {cosmo}")
        self._om0, self._w0 = float(cosmo.omega_m), float(cosmo.w)
        self._i_om = (self.space.names.index("cosmology.omega_m")
                      if "cosmology.omega_m" in priors else -1)
        self._i_w = self.space.names.index("cosmology.w") if "cosmology.w" in priors else -1
        zs, self._slices = [], []
        for lk in self.likelihoods:
            z = np.atleast_1d(np.asarray(getattr(lk, "redshifts", ()), dtype=float))
            bad = z[~(z > mass.z_lens)]
            if bad.size:
                raise ValueError(f"likelihood {lk.name!r}: source redshifts {bad.tolist()} must be "
                                 f"> z_lens = {mass.z_lens}")
            self._slices.append(slice(len(zs), len(zs) + z.size))
            zs.extend(z.tolist())
        self._zs = np.array(zs, dtype=float)
        self._dls = np.empty(self._zs.size)
        self._dls_fixed = (np.asarray(cosmo.dls_ds(mass.z_lens, self._zs), dtype=float).reshape(-1)
                           if self._zs.size else np.empty(0))
        self._names = self.space.names
        # free family redshifts "family.<id>.z": theta index -> positions in self._zs
        zi, zpos = [], []
        for n in self.space.names:
            if n in family_keys:
                for k, j in family_keys[n]:
                    zi.append(self.space.names.index(n))
                    zpos.append(self._slices[k].start + j)
        self._zfree_i = np.array(zi, dtype=np.int64)
        self._zfree_pos = np.array(zpos, dtype=np.int64)
        self._zfree_z = np.empty(len(zi))
        self._zfree_dls = np.empty(len(zi))
        self._dls_work = self._dls_fixed.copy()
        self._zl = float(mass.z_lens)
        # the compiled path of log_prob (curling._compiled), None when the model is outside it
        self._compiled = CompiledPath.build(self)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_compiled"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        # the compiled path writes into the unpickled FastMass packs
        self._compiled = CompiledPath.build(self)

    def _family_keys(self):
        """``{"family.<id>.z": [(likelihood index, family index), ...]}`` of the likelihoods whose
        ``redshifts`` are per family (``family_names``, or the families of their ``images``);
        ``<id>`` is the family name without a trailing ``.`` (Lenstool's ``1.1, 1.2`` -> ``1``)."""
        keys = {}
        for k, lk in enumerate(self.likelihoods):
            names = getattr(lk, "family_names", None)
            if names is None:
                fams = getattr(getattr(lk, "images", None), "families", None)
                names = None if fams is None else [f.name for f in fams]
            nz = np.atleast_1d(np.asarray(getattr(lk, "redshifts", ()), dtype=float)).size
            if names is None or len(names) != nz:
                continue
            for j, nm in enumerate(names):
                keys.setdefault(f"family.{str(nm).rstrip('.') or nm}.z", []).append((k, j))
        return keys

    # -- construction helpers ---------------------------------------------------------------
    @classmethod
    def paper_setting(cls, cluster: Any, likelihood: Any = "image_plane",
                      options: Mapping[str, Any] | None = None, images: Any = None,
                      component: str = "halo1") -> Model:
        """The paper's run on a mock cluster (paper Sect. 4): ``component``'s 7 parameters and
        (omega_m, w) free with the default uniform priors, three families as constraints.

        Parameters
        ----------
        cluster : curling.clusters.MockCluster
        likelihood : str, object or a list of them
            A registered name or a likelihood class, built for the cluster by the class's
            ``for_cluster`` (``"image_plane"``, ``"source_plane"``: the observed images;
            ``"pixelated"``: the cluster's pixel image and modelling sources), an instance
            (used as is), or a list (a joint likelihood: the log-likelihoods add).
        options : dict, optional
            Extra options for the likelihood (``images`` defaults to ``cluster.images``).
        images : curling.Images, optional
            The point-image constraints (default: the observed, noisy ``cluster.images``).
        component : str
            The component whose parameters are free.

        Returns
        -------
        Model
        """
        names = likelihood if isinstance(likelihood, (list, tuple)) else [likelihood]
        observations = None if images is None else {"images": images}
        lk = []
        for one in names:
            if isinstance(one, str) or inspect.isclass(one):
                # the plugin class says how it is built for a cluster (Likelihood.for_cluster)
                lk.append(plugins.likelihood_for_cluster(one, cluster, observations, options))
            else:
                lk.append(one)
        return cls(cluster.mass, lk, paper_priors(cluster.truth, component))

    # -- the parameter space ---------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the free parameters, in the order of theta."""
        return self._names

    @property
    def ndim(self) -> int:
        """Number of free parameters."""
        return self.space.ndim

    @property
    def priors(self) -> dict[str, Prior]:
        """``{name: Prior}`` of the free parameters, in the order of theta."""
        return self.space.priors

    def __repr__(self) -> str:
        return (f"Model({self.ndim} free: {list(self._names)}; likelihoods "
                f"{[lk.name for lk in self.likelihoods]})")

    def fingerprint(self) -> str:
        """A string identifying this model (used to refuse checkpoints and pools of another one).

        A SHA-256 of the model's declared structure: the free parameters and their priors, the
        mass model (components and their values, cosmology) and the likelihoods (class, data
        arrays, options), by :func:`curling._validate.structure_hash`. It hashes no computed
        result, so it is identical in every process and with any number of Numba threads.
        """
        return "model-sha256:" + structure_hash(
            "curling.Model", list(self._names), [self.priors[n] for n in self._names],
            self.mass, list(self.likelihoods), list(self.cosmology_free))

    def theta_from(self, values: Mapping[str, float]) -> np.ndarray:
        """The theta of a dict (e.g. ``cluster.truth["params"]``; extra keys are ignored)."""
        missing = [n for n in self._names if n not in values]
        if missing:
            raise ValueError(f"values lack the free parameters {missing}")
        return np.array([float(values[n]) for n in self._names])

    def mass_at(self, theta: Sequence[float] | Mapping[str, float]) -> tuple[MassModel, Any]:
        """The mass model and the cosmology at ``theta`` (or a dict of values).

        Raises
        ------
        InvalidTheta
            (a ValueError) when ``log_prob(theta)`` is ``-inf`` because ``theta`` is outside
            the prior or a profile's domain (e.g. ``r_core >= r_cut``): the same verdict as
            :meth:`log_prob`; test it first with :meth:`invalid` to skip such draws.

        Returns
        -------
        (MassModel, Cosmology)
            The mass model with the free mass parameters replaced (kpc radii converted with the
            fiducial cosmology, as in the fit) and the cosmology whose distance ratios the fit
            used (the fiducial one with the sampled ``omega_m``, ``w``); evaluate it as
            ``mass.magnification(x, y, z_s, cosmology=cosmology)``.
        """
        if hasattr(theta, "keys"):
            vals = dict(theta)
            full = all(n in vals for n in self._names)
            t = np.array([float(vals[n]) for n in self._names]) if full else None
        else:
            t = self.space.check_theta(theta)
            vals = dict(zip(self._names, t.tolist()))
        if t is not None:
            why = self.invalid(t)
            if why:
                raise InvalidTheta(f"mass_at: theta is not a valid model ({why}); log_prob is "
                                   f"-inf there (theta = {dict(zip(self._names, t.tolist()))})")
        mvals = {k: v for k, v in vals.items() if k.partition(".")[0] in self.mass.names}
        try:
            mass = self.mass.replace(mvals) if mvals else self.mass
        except ValueError as exc:
            raise InvalidTheta(f"mass_at: the values are not a valid model: {exc}") from None
        cos = {k.partition(".")[2]: v for k, v in vals.items() if k in COSMOLOGY_PARAMS}
        if "h0" in cos:  # cosmology.h0 is H0 in km/s/Mpc; Cosmology.h = H0 / 100
            cos["h"] = cos.pop("h0") / 100.0
        cosmo = self.mass.cosmology.clone(**cos) if cos else self.mass.cosmology
        return mass, cosmo

    def invalid(self, theta: Sequence[float]) -> str:
        """Why ``theta`` has no model (``log_prob = -inf`` without evaluating the data), or ``""``.

        The one verdict used by :meth:`log_prob` and :meth:`mass_at`: ``theta`` is outside the
        prior's support, or its values are outside a profile's domain (e.g. ``r_core >= r_cut``,
        ``e`` outside [0, 1)). Use it to skip such draws in loops over prior or posterior
        samples (``[model.mass_at(t) for t in draws if not model.invalid(t)]``).

        Raises
        ------
        ValueError
            For a NaN parameter (as :meth:`log_prob`).
        """
        t = self.space.check_theta(theta)
        if np.isnan(t).any():
            self._nan(t, "theta")
        tl = t.tolist()
        if not self.space.log_prior(tl) > -math.inf:
            return "outside the prior's support"
        if self.fast.packs(dict(zip(self._names, tl))) is None:
            return "parameter values outside a profile's domain, e.g. r_core >= r_cut"
        return ""

    # -- the probability ---------------------------------------------------------------------
    def log_prior(self, theta: Sequence[float]) -> float:
        """Sum of the log prior densities (``-inf`` outside the support)."""
        t = self.space.check_theta(theta)
        lp = self.space.log_prior(t)
        if lp != lp or (lp == -math.inf and np.isnan(t).any()):
            self._nan(t, "theta")
        return lp

    def _nan(self, t, what):
        bad = [n for n, v in zip(self._names, t) if v != v]
        raise ValueError(f"NaN in {what}: parameters {bad or list(self._names)} "
                         f"(theta = {dict(zip(self._names, t.tolist()))})")

    def _log_like(self, tl):
        """Sum of the log-likelihoods for a validated theta (a list of floats)."""
        params = dict(zip(self._names, tl))
        packs = self.fast.packs(params)
        if packs is None:
            return -math.inf
        if self._zfree_i.size:
            zf = self._zfree_z
            for k in range(zf.size):
                zf[k] = tl[self._zfree_i[k]]
                if not zf[k] > self._zl:
                    return -math.inf
        if self.cosmology_free:
            om = tl[self._i_om] if self._i_om >= 0 else self._om0
            w = tl[self._i_w] if self._i_w >= 0 else self._w0
            if self._zfree_i.size:
                self._zs[self._zfree_pos] = self._zfree_z
            dls = dls_ds_fast(self._zl, self._zs, om, w, self._dls)
        elif self._zfree_i.size:
            # fixed families keep their cached ratios; only the free ones are recomputed
            dls = self._dls_work
            self.mass.cosmology.dls_ds_many(self._zl, self._zfree_z, self._zfree_dls)
            dls[self._zfree_pos] = self._zfree_dls
        else:
            dls = self._dls_fixed
        total = 0.0
        shared = {}  # one per call: what a likelihood leaves for the next ones (State.shared)
        for lk, sl in zip(self.likelihoods, self._slices):
            v = lk.log_likelihood(State(params, dls[sl], packs, self.fast, shared))
            if v != v:
                raise ValueError(f"likelihood {lk.name!r} returned NaN at "
                                 f"{params}")
            total += v
            if total == -math.inf:
                return total
        return float(total)

    def log_likelihood(self, theta: Sequence[float]) -> float:
        """Sum of the likelihoods' ``log_likelihood`` at theta (not checked against the prior)."""
        t = self.space.check_theta(theta)
        if np.isnan(t).any():
            self._nan(t, "theta")
        if self._compiled is not None:
            return self._compiled.log_likelihood(self, t)
        return self._log_like(t.tolist())

    def log_prob(self, theta: Sequence[float]) -> float:
        """``log_prior + log_likelihood``; ``-inf`` outside the prior without evaluating the
        likelihoods; a NaN parameter or likelihood raises ValueError naming the parameters."""
        t = self.space.check_theta(theta)
        if self._compiled is not None:
            return self._compiled.log_prob(self, t)
        tl = t.tolist()
        lp = self.space.log_prior(tl)
        if lp == -math.inf or lp != lp:
            if lp != lp or np.isnan(t).any():
                self._nan(t, "theta")
            return -math.inf
        return lp + self._log_like(tl)

    __call__ = log_prob

    @property
    def batched(self) -> bool:
        """True when :meth:`log_prob_batch` evaluates all its points in one compiled call per
        likelihood (every likelihood supports it: the source plane with free dPIE components);
        otherwise it calls :meth:`log_prob` point by point."""
        return self._compiled is not None and self._compiled.batched

    def log_prob_batch(self, thetas: Any, log_likelihood: bool = False) -> Any:
        """:meth:`log_prob` of many points at once (e.g. all walkers of an ensemble sampler).

        Parameters
        ----------
        thetas : array (n, ndim)
            The points, one per row (each in the units of its parameters).
        log_likelihood : bool
            Also return the log-likelihoods (``-inf`` outside the prior, as emcee's blobs).

        Returns
        -------
        ndarray (n,) or (ndarray (n,), ndarray (n,))
            ``log_prob`` of each row, identical bit for bit to ``[log_prob(t) for t in thetas]``
            and independent of the number of threads (:attr:`batched`: one compiled call per
            likelihood, parallel over the rows); with ``log_likelihood=True`` also the
            log-likelihoods.

        Raises
        ------
        ValueError
            For a wrong shape or a NaN parameter (naming the parameters), as :meth:`log_prob`.
        """
        try:
            ts = np.asarray(thetas, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"thetas must be an array (n, {self.ndim}) of floats "
                            f"{list(self._names)}, got {thetas!r}") from None
        if ts.ndim != 2 or ts.shape[1] != self.ndim:
            raise ValueError(f"thetas must have shape (n, {self.ndim}) for {list(self._names)}, "
                             f"got shape {ts.shape}")
        if self.batched:
            lp, ll = self._compiled.batch(self, np.ascontiguousarray(ts))
        else:
            lp = np.empty(ts.shape[0])
            ll = np.empty(ts.shape[0])
            for i, t in enumerate(ts):
                prior = self.log_prior(t)
                if prior == -math.inf:
                    lp[i] = ll[i] = -math.inf
                else:
                    ll[i] = self.log_likelihood(t)
                    lp[i] = prior + ll[i]
        return (lp, ll) if log_likelihood else lp

    def prior_transform(self, u: Sequence[float]) -> np.ndarray:
        """Unit cube -> theta (for nested sampling)."""
        return self.space.prior_transform(u)

    # -- sampling ----------------------------------------------------------------------------
    def sample(self, sampler: Any = "emcee", **options: Any) -> Any:
        """Run a sampler plugin (:func:`curling.plugins.available_samplers`) on this model.

        A sampler plugin is a class (constructed with ``options``, then ``.run(model)``), an
        object with ``.run(model, **options)``, or a function ``f(model, **options)``.
        """
        if isinstance(sampler, str) and sampler not in plugins.available_samplers():
            have = ", ".join(plugins.available_samplers()) or "none installed"
            raise ValueError(f"unknown sampler {sampler!r}; available samplers: {have}. Samplers "
                             f"register under the entry-point group {plugins.SAMPLER_GROUP!r} "
                             f"(see docs/plugins.md)")
        s = plugins.get_sampler(sampler)
        if inspect.isclass(s):
            return s(**options).run(self)
        if callable(getattr(s, "run", None)):
            return s.run(self, **options)
        return s(self, **options)
