"""The likelihood plugin protocol (see ``docs/plugins.md``).

A likelihood is a class with

* ``name`` (str): the name it is registered under (entry-point group ``curling.likelihoods``);
* an explicit constructor (keyword options, no ``**kwargs``, so a misspelt option fails at once);
* ``setup(context)``: called once by :class:`curling.Model` with a :class:`ModelContext`; it may
  cache the fixed part of the mass model at its data points (``context.fast.at(x, y,
  hessian=True)``) and must set
    - ``redshifts``: the source redshifts it needs (a 1-D float array, one per source/family); the
      Model computes their ``D_ls/D_s`` once per call for all likelihoods together,
    - ``nuisance``: ``{name: Prior}`` of its own free parameters (may be empty);
* ``log_likelihood(state)``: a float for one parameter point, ``-inf`` allowed (an impossible
  model), NaN is an error. ``state`` is a :class:`State`.

:class:`Likelihood` is a convenience base class; any object with these members works.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .._constants import LN_4PI2

__all__ = ["Likelihood", "PointLikelihood", "ModelContext", "State", "LN_4PI2"]


class ModelContext:
    """What a likelihood receives in ``setup``.

    Attributes
    ----------
    mass : MassModel
        The mass model at its fixed values.
    free_names : tuple of str
        All free parameter names of the Model (mass, cosmology and nuisance).
    fast : curling.mass.FastMass
        The fast-mass factory: ``fast.at(x, y, hessian=True)`` caches the fixed components at
        points; ``fast.deflection_unit`` / ``fast.hessian_unit`` evaluate the full model at new
        points (D_ls/D_s = 1).
    cosmology : Cosmology
        The fiducial cosmology (it fixes the kpc -> arcsec conversion).
    likelihoods : tuple
        All likelihoods of the Model (this one included), e.g. to refuse a combination that
        counts the same data twice.
    """

    def __init__(self, mass, free_names, fast, likelihoods=()):
        self.mass = mass
        self.free_names = tuple(free_names)
        self.fast = fast
        self.likelihoods = tuple(likelihoods)
        self.cosmology = mass.cosmology
        self.z_lens = mass.z_lens

    def __repr__(self):
        return f"ModelContext(free={list(self.free_names)}, {self.mass!r})"


class State:
    """One parameter point as seen by a likelihood.

    Attributes
    ----------
    params : dict
        ``{name: float}`` of the free parameters (fixed ones are in ``context.mass``).
    dls_ds : ndarray
        ``D_ls/D_s`` of the likelihood's ``redshifts`` (same order) for the sampled cosmology.
    packs : dict
        ``{kind: curling.mass.Pack}``: the struct of arrays of the free mass components at these
        parameters (pass it to the PointCache / FastMass evaluations; ``packs[kind].block`` holds
        the same numbers as one 2-D array, fields x lenses, for compiled loops). Read the free
        components from here, not from arrays kept since ``setup``.
    fast : FastMass
        The fast-mass factory of the Model (the same as ``context.fast``).
    shared : dict
        A dict shared by the States of all likelihoods within one ``Model.log_prob`` call (new at
        every call): a likelihood may leave results there for the ones after it (the image-plane
        likelihood leaves its predicted images, which the time-delay likelihood reuses).
    """

    __slots__ = ("params", "dls_ds", "packs", "fast", "shared")

    def __init__(self, params, dls_ds, packs, fast, shared=None):
        self.params = params
        self.dls_ds = dls_ds
        self.packs = packs
        self.fast = fast
        self.shared = {} if shared is None else shared

    def mass_model(self):
        """The full :class:`MassModel` at these parameters (slow: builds the dataclasses)."""
        m = self.fast.mass
        return m.replace({k: v for k, v in self.params.items() if k.partition(".")[0] in m.names})


class Likelihood:
    """Optional base class of likelihood plugins (see the module docstring).

    Attributes
    ----------
    name : str
        The name the plugin is registered under.
    kind : str
        What the likelihood compares, for ``curling report``: ``"point"`` (image positions, the
        default) or ``"pixelated"`` (pixels); a fit of another kind is reported on its own.
    presearch : tuple of str
        The likelihoods (plugin names, cheapest first) whose posteriors lead the blind start of
        a fit with this one (:func:`curling.search.search` through ``curling fit``): the
        source-plane likelihood by default (finite almost everywhere); the pixelated likelihood
        adds the image-plane one (docs/sampling.md). A name equal to the fit's own likelihood
        is skipped.
    nuisance : dict of str to Prior
        The likelihood's own free parameters (set by ``setup`` at the latest).
    redshifts : sequence of float
        The source redshifts whose ``D_ls/D_s`` the likelihood needs (set by ``setup`` at the
        latest).
    """

    name: str = ""
    kind: str = "point"
    presearch: tuple = ("source_plane",)
    nuisance: dict = {}
    redshifts: Any = ()

    def setup(self, context: ModelContext) -> None:  # pragma: no cover - interface
        """Prepare for sampling: cache what does not change, set ``redshifts``, ``nuisance``."""
        raise NotImplementedError

    def log_likelihood(self, state: State) -> float:  # pragma: no cover - interface
        """The log-likelihood at one parameter point (``-inf`` allowed, NaN is an error)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    @classmethod
    def for_cluster(cls, cluster: Any, observations: Mapping[str, Any] | None = None,
                    **options: Any) -> Likelihood:
        """The likelihood of a mock cluster's observations (used by ``Model.paper_setting``).

        Parameters
        ----------
        cluster : curling.clusters.MockCluster
            The mock cluster: its observations and its modelling sources.
        observations : mapping, optional
            Observations replacing the cluster's own, keyed like the attributes of the cluster
            (``"images"``, ``"pixel_image"``; :func:`curling.clusters.read` returns such a
            mapping for a run directory).
        **options
            Constructor options; they take precedence over what is taken from the cluster.

        Returns
        -------
        Likelihood
            A new instance (not yet ``setup``).

        Raises
        ------
        NotImplementedError
            For a plugin that does not say how it is built for a cluster (this default).
        """
        raise NotImplementedError(
            f"the likelihood plugin {cls.name or cls.__name__!r} ({cls.__module__}."
            f"{cls.__qualname__}) cannot be built for a mock cluster or a run directory: it does "
            f"not define the classmethod for_cluster(cluster, observations=None, **options). "
            f"Define it, or construct the likelihood yourself and pass the instance to "
            f"curling.Model (docs/plugins.md)")

    @classmethod
    def from_run(cls, run: Any, cluster: Any = None,
                 observations: Mapping[str, Any] | None = None, **options: Any) -> Likelihood:
        """The likelihood of the observations in a run directory (``curling fit``).

        Parameters
        ----------
        run : curling.runs.RunDir
            The run directory (``run.cluster()`` and ``run.data()`` are read unless given).
        cluster : curling.clusters.MockCluster, optional
            ``run.cluster()``, when already loaded.
        observations : mapping, optional
            ``run.data()``, when already read.
        **options
            Constructor options.

        Returns
        -------
        Likelihood
            ``cls.for_cluster(cluster, observations, **options)``.
        """
        cluster = run.cluster() if cluster is None else cluster
        observations = run.data() if observations is None else observations
        return cls.for_cluster(cluster, observations, **options)

    @classmethod
    def _build(cls, options: Mapping[str, Any]) -> Likelihood:
        """An instance from constructor options, checked like a plugin chosen by name."""
        from ..plugins import get_likelihood
        return get_likelihood(cls, options)

    @staticmethod
    def _observed(cluster: Any, observations: Mapping[str, Any] | None, name: str) -> Any:
        """``observations[name]`` when given, else the cluster's attribute ``name``."""
        if observations is not None and observations.get(name) is not None:
            return observations[name]
        return getattr(cluster, name)


class PointLikelihood(Likelihood):
    """Base class of the likelihoods of point images (image plane, source plane): built for a
    mock cluster from its observed image catalogue."""

    @classmethod
    def for_cluster(cls, cluster: Any, observations: Mapping[str, Any] | None = None,
                    **options: Any) -> Likelihood:
        """The likelihood of a mock cluster's observed point images.

        Parameters
        ----------
        cluster : curling.clusters.MockCluster
        observations : mapping, optional
            ``observations["images"]`` replaces ``cluster.images`` (the observed catalogue).
        **options
            Constructor options (an ``images`` option takes precedence).

        Returns
        -------
        Likelihood
            An instance of this class.
        """
        if "images" not in options:
            options["images"] = cls._observed(cluster, observations, "images")
        return cls._build(options)
