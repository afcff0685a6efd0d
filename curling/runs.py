"""Run directories: simulate a mock cluster, fit it, and find the fits again (the CLI's engine).

Layout of a run directory ``DIR``::

    DIR/model.json, model.par                          the starting model and its priors
    DIR/images.ecsv, pixels.fits, ...                  the observations (``curling simulate``)
    DIR/truth.json                                     the input values: reports only, never a fit
    DIR/fits/<likelihood>-<sampler>/results.h5         a fit (Results, no pickle)
    DIR/fits/<likelihood>-<sampler>/checkpoint.h5      its checkpoint (resumed when present)
    DIR/fits/<likelihood>-<sampler>/fit.json           the settings and timing of the fit
    DIR/report/                                        written by ``curling report``
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import plugins
from ._files import atomic_write
from .clusters.mock import read as read_mock
from .io.model_file import MODEL_FILE, ModelFile, read_model_file
from .model import Model

# LIKELIHOODS, SHORT and PAPER are provided by the module's __getattr__ (views of the plugins)
__all__ = ["RunDir", "build_model", "fit", "write_model_par", "LIKELIHOODS", "SHORT",  # noqa: F822
           "PAPER"]

#: the stopping rule (log_prob units) of the Nelder-Mead runs of a blind start
#: (:func:`curling.search.search`'s ``ftol``; docs/sampling.md)
SEARCH_FTOL = 0.01
#: the starts of the walkers :func:`fit` knows ("search" is the default; "truth" reads the
#: input values and is for tests and comparisons only)
STARTS = ("search", "map", "prior", "truth")
#: the presearch likelihood of the staged search (finite almost everywhere), for a likelihood
#: class that does not declare its own ``presearch``
PRESEARCH = "source_plane"


def __getattr__(name: str) -> Any:
    # LIKELIHOODS, SHORT, PAPER: views of the installed plugins (each plugin class carries its
    # own settings: ``EmceeSampler.SHORT``, ``DynestySampler.PAPER``, ...)
    if name == "LIKELIHOODS":
        return plugins.available_likelihoods()
    if name in ("SHORT", "PAPER"):
        out = {}
        for s in plugins.available_samplers():
            setting = getattr(plugins.sampler_class(s), name, None)
            if setting:
                out[s] = dict(setting)
        return out
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class RunDir:
    """A run directory written by :meth:`curling.clusters.MockCluster.save`: the model file
    (``model.json``) and the observations; ``truth.json``, when present, is read by reports and
    comparisons only."""

    path: str

    def __post_init__(self):
        p = os.fspath(self.path)
        if not os.path.isfile(os.path.join(p, MODEL_FILE)):
            old = os.path.isfile(os.path.join(p, "truth.json"))
            raise ValueError(f"{p!r} is not a run directory (no {MODEL_FILE}, the starting model "
                             f"and priors"
                             + ("; it was written by an older curling: simulate it again"
                                if old else "")
                             + f"); make one with 'curling simulate CLUSTER --out {p}'")
        object.__setattr__(self, "path", p)

    def model_file(self):
        """The starting model and its priors (:class:`curling.io.model_file.ModelFile`)."""
        return read_model_file(os.path.join(self.path, MODEL_FILE))

    @property
    def has_truth(self) -> bool:
        """Whether the directory holds ``truth.json`` (a simulation's input values)."""
        return os.path.isfile(os.path.join(self.path, "truth.json"))

    @property
    def truth(self) -> dict:
        """The contents of ``truth.json`` (cluster, seed, true parameters, ...), for reports and
        comparisons; a fit never reads it."""
        p = os.path.join(self.path, "truth.json")
        if not os.path.isfile(p):
            raise ValueError(f"{self.path!r} has no truth.json (the input values of a "
                             f"simulation); only reports and start='truth' need it")
        with open(p) as fh:
            return json.load(fh)

    def cluster(self):
        """The mock cluster this directory was simulated from (same name, seed, reading), for
        reports and comparisons (it carries the truth)."""
        from .clusters.mock import load
        m = self.model_file()
        return load(m.cluster, seed=m.seed, ellipticity=m.ellipticity)

    def data(self):
        """The observations on disk (see :func:`curling.clusters.read`), without the truth."""
        return read_mock(self.path, with_truth=False)

    def fit_dir(self, likelihood: str | list[str], sampler: str,
                likelihood_options: dict[str, Any] | None = None) -> str:
        """The directory of a fit: ``DIR/fits/<likelihood>-<sampler>`` (joint: ``a+b``); with
        likelihood options, each is appended to the likelihood part (``pixelated_free_sources``
        for ``{"free_sources": True}``, ``_<option>=<value>`` otherwise)."""
        name = likelihood if isinstance(likelihood, str) else "+".join(likelihood)
        for k, v in (likelihood_options or {}).items():
            name += f"_{k}" if v is True else f"_{k}={v}"
        return os.path.join(self.path, "fits", f"{name}-{sampler}")

    def fits(self):
        """``{name: directory}`` of the finished fits (those with a results file)."""
        root = os.path.join(self.path, "fits")
        if not os.path.isdir(root):
            return {}
        return {d: os.path.join(root, d) for d in sorted(os.listdir(root))
                if os.path.isfile(os.path.join(root, d, "results.h5"))}


def build_model(run: str | os.PathLike | RunDir, likelihood: str | list[str],
                cluster: Any = None,
                observations: dict[str, Any] | None = None,
                free: dict[str, Any] | None = None,
                likelihood_options: dict[str, Any] | None = None) -> tuple[Model, Any]:
    """The Model of a run directory: its model file and its observations (never its truth).

    The mass model, the free parameters and their priors come from ``model.json`` (by default
    the paper's: Halo1's 7 parameters and Omega_m, w, paper Sect. 4), changed by the
    likelihood classes that define ``fit_priors(priors, model_file)`` (the time-delay
    likelihood frees H0 and fixes Omega_m and w); a class that defines ``fit_options(classes)``
    gets those default constructor options for the fit's combination of likelihoods (the
    time-delay likelihood marginalises over its source without a point-image term); each
    likelihood is built by its plugin class (:meth:`curling.likelihoods.Likelihood.from_run`)
    from the observations and the model file (the pixelated likelihood's source model).

    Parameters
    ----------
    run : str, path or RunDir
    likelihood : str or list of str
        A likelihood plugin's name, or a list of them (a joint fit: the log-likelihoods add).
    cluster : ModelFile, optional
        ``run.model_file()``, when already read (a MockCluster given here is returned as is;
        the model is still the model file's).
    observations : dict, optional
        ``run.data()``, when already read.
    free : dict, optional
        ``{name: Prior}`` replacing the free parameters above.
    likelihood_options : dict, optional
        Constructor options (e.g. ``{"free_sources": True}``), each given to the likelihoods
        whose constructor takes it (:func:`split_likelihood_options`).

    Returns
    -------
    (Model, ModelFile or the given cluster)
    """
    run = run if isinstance(run, RunDir) else RunDir(run)
    classes = [plugins.likelihood_class(n) for n in _names(likelihood)]  # fail before reading
    mf = cluster if isinstance(cluster, ModelFile) else run.model_file()
    data = run.data() if observations is None else observations
    per = split_likelihood_options(classes, likelihood_options)
    per = [{**d, **o} for d, o in zip(fit_defaults(classes), per)]
    lks = [plugins.likelihood_from_run(c, run, mf, data, o) for c, o in zip(classes, per)]
    if free is None:
        free = _default_free(classes, mf)
    return Model(model_mass(mf), lks, free=dict(free)), (mf if cluster is None else cluster)


def _default_free(classes, mf):
    """The default free parameters of a fit with these likelihood classes: the model file's,
    changed by each class's ``fit_priors``."""
    free = mf.priors()
    for c in classes:
        adjust = getattr(c, "fit_priors", None)
        if callable(adjust):
            free = adjust(free, mf)
    return free


def fit_defaults(classes: list[Any]) -> list[dict[str, Any]]:
    """The default constructor options of each likelihood class in a fit with these classes
    (``cls.fit_options(classes)`` where a class defines it, e.g. the time-delay likelihood
    marginalises over its source when no point-image term fits the positions).

    Parameters
    ----------
    classes : list of likelihood classes

    Returns
    -------
    list of dict, one per class
    """
    out = []
    for c in classes:
        hook = getattr(c, "fit_options", None)
        out.append(dict(hook(classes)) if callable(hook) else {})
    return out


def split_likelihood_options(classes: list[Any],
                             options: dict[str, Any] | None) -> list[dict[str, Any]]:
    """Give each option to the likelihood classes whose constructor takes it.

    Parameters
    ----------
    classes : list of likelihood classes
    options : dict, optional
        Constructor options, e.g. ``{"free_sources": True}``.

    Returns
    -------
    list of dict, one per class

    Raises
    ------
    ValueError
        For an option that no likelihood of the fit takes.
    """
    import inspect
    opts = dict(options or {})
    out, taken = [], set()
    for c in classes:
        params = inspect.signature(c.__init__).parameters
        mine = {k: v for k, v in opts.items() if k in params}
        taken.update(mine)
        out.append(mine)
    left = [k for k in opts if k not in taken]
    if left:
        raise ValueError(f"the likelihood option(s) {left} apply to none of the fit's "
                         f"likelihoods {[getattr(c, 'name', c.__name__) for c in classes]}")
    return out


def start_values(model: Model) -> dict[str, float]:
    """The start values the likelihoods declare for their own free parameters
    (``likelihood.start_values()``, e.g. the input values of free sources)."""
    out = {}
    for lk in model.likelihoods:
        f = getattr(lk, "start_values", None)
        if callable(f):
            out.update(f())
    return out


def fit(run: str | os.PathLike | RunDir, likelihood: str | list[str] = "image_plane",
        sampler: str = "emcee", options: dict | None = None, start: str = "search",
        seed: int = 0, processes: int = 1, progress: bool = True,
        log: Any = None, search_options: dict | None = None,
        likelihood_options: dict[str, Any] | None = None) -> tuple[Any, str]:
    """Fit a run directory and save the Results; resumes from its checkpoint.

    Parameters
    ----------
    run : str or RunDir
    likelihood : str or list of str
        A likelihood plugin's name (``"image_plane"``, ``"source_plane"``, ``"pixelated"``, a
        third-party plugin that defines ``for_cluster``) or a list (joint).
    sampler : str
        A sampler plugin's name (``"emcee"``, ``"dynesty"``, ...).
    options : dict, optional
        Sampler options (default: the sampler class's ``SHORT`` setting; its ``PAPER`` is the
        paper's setting).
    start : {"search", "map", "prior", "truth"}
        For a sampler that takes start positions (``takes_start``, e.g. emcee's walkers):
        ``"search"`` (default) runs the staged blind search of :func:`curling.search.search`
        from the priors (presearch on the source-plane likelihood of the same images, then on
        the other likelihoods the fit's likelihood classes declare in ``presearch``: the image
        plane before the pixels) and
        starts the walkers around its mode with the spread of the local curvature; ``"map"``
        a ball around a multi-start MAP fit (8 source-plane starts, refined on the fit's
        likelihood); ``"prior"`` draws from the prior (fails for the image-plane likelihood,
        whose log-likelihood is -inf for most prior draws); ``"truth"`` a small ball around
        the input values of ``truth.json`` (for tests and comparisons only: it knows the
        answer).
    seed : int
    processes : int
        Worker processes (``curling.parallel.pool``); 1 runs serially (the search is serial
        and seeded: its result does not depend on ``processes``).
    progress : bool
        Progress lines of the search and the sampler.
    log : callable(str), optional
        Where the search's progress lines go (default ``print`` when ``progress``).
    search_options : dict, optional
        Options of :func:`curling.search.search` (e.g. ``{"target_maxiter": 300}``, a budget
        for an expensive likelihood); ``ftol`` defaults to :data:`SEARCH_FTOL` (0.01 in
        ``log_prob``: the climbs stop there instead of spending their budget).
    likelihood_options : dict, optional
        Likelihood constructor options (``{"free_sources": True}``: the pixelated sources' shape
        parameters free, fluxes solved; :func:`split_likelihood_options`); recorded in
        ``fit.json`` and in the fit directory's name (``<likelihood>_free_sources-<sampler>``).

    Returns
    -------
    (Results, directory of the fit)
    """
    run = run if isinstance(run, RunDir) else RunDir(run)
    cls = plugins.sampler_class(sampler)
    if start not in STARTS:
        raise ValueError(f"start must be one of {list(STARTS)}, got {start!r}")
    if options is None:
        short = getattr(cls, "SHORT", None)
        if not short:
            raise ValueError(f"the sampler {sampler!r} declares no SHORT setting; give its "
                             f"options")
        options = short
    opts = dict(options)
    lk_opts = dict(likelihood_options or {})
    model, cluster = build_model(run, likelihood, likelihood_options=lk_opts)
    out = run.fit_dir(likelihood, sampler, lk_opts)
    os.makedirs(out, exist_ok=True)
    opts.setdefault("seed", seed)
    opts.setdefault("progress", progress)
    checkpoint = getattr(cls, "checkpoint_name", None)
    if checkpoint:
        opts.setdefault("checkpoint", os.path.join(out, checkpoint))
    t0 = time.perf_counter()
    found = None
    if getattr(cls, "takes_start", False) and start != "prior" and "start" not in opts:
        if start == "truth":
            opts["start"] = model.theta_from({**run.truth["params"], **start_values(model)})
        elif start == "map":
            opts["start"] = _map_start(run, model, likelihood, seed, cluster=cluster)
        else:
            found = _search_start(run, model, likelihood, seed, cluster,
                                  (log or print) if progress else None, search_options)
            nwalkers = opts.get("nwalkers") or max(32, 4 * model.ndim)
            opts["start"] = found.walkers(int(nwalkers), model, seed=seed)
    if processes > 1:
        from .parallel import pool
        with pool(processes, model) as p:
            res = model.sample(sampler, pool=p, **opts)
    else:
        res = model.sample(sampler, **opts)
    dt = time.perf_counter() - t0
    res.save(os.path.join(out, "results.h5"))
    best = _best_fit_numbers(model, res)
    record = getattr(cls, "fit_record", None)
    meta = {"format": 1, "likelihood": likelihood, "sampler": sampler,
            "likelihood_options": lk_opts,
            "likelihood_defaults": dict(zip(_names(likelihood), fit_defaults(
                [plugins.likelihood_class(n) for n in _names(likelihood)]))),
            "options": {k: v for k, v in opts.items() if k not in ("start", "progress")},
            "start": start, "seed": seed, "processes": processes, "seconds": dt,
            **best,
            "search": None if found is None else {
                "theta": found.theta.tolist(), "log_prob": found.log_prob, "ncall": found.ncall,
                "seconds": found.seconds, "stages": found.stages},
            **(record(res) if callable(record) else {"n_log_prob": None})}
    with atomic_write(os.path.join(out, "fit.json")) as tmp:
        with open(tmp, "w") as fh:
            json.dump(meta, fh, indent=1, default=_jsonable)
    return res, out


def _best_fit_numbers(model, res):
    """ln L and the positive chi2 (squared normalised residuals, without the likelihood's
    normalisation; :func:`curling.model_eval.chi2_at`) of the best sample; the chi2 is None for
    a likelihood that defines none."""
    from .model_eval import chi2_at
    b = res.best_index
    try:
        chi2 = float(chi2_at(model, res.samples[b]))
    except (TypeError, ValueError):
        chi2 = None
    return {"lnL_best": float(res.log_likelihood[b]), "chi2_best": chi2}


def _map_start(run, model, likelihood, seed, cluster=None):
    """A MAP fit to start the walkers.

    A multi-start fit (8 prior draws) on the first presearch likelihood of the fit
    (:func:`_presearch_names`: the source plane, finite almost everywhere), then refined in turn
    on each further presearch likelihood the fit's likelihood classes declare (the image plane
    before the pixels) and last on the fit's own likelihood, each from the previous optimum
    (the image-plane likelihood is -inf for most prior draws: they lose an image; the
    pixelated mode is found from the image-plane optimum, not from the source plane's). No
    refinement when the fit's likelihood is the source plane.
    """
    import math

    from .optimize import find_map
    chain = _presearch_names(likelihood) or [PRESEARCH]
    pre_model, _ = build_model(run, chain[0], cluster, free=model.priors)
    res = find_map(pre_model, nstart=8, seed=seed)
    if _names(likelihood) == _names(chain[0]):
        return res
    values, stage = dict(zip(pre_model.param_names, res.theta)), chain[0]
    for name in chain[1:] + [likelihood]:
        m = model if name is likelihood else build_model(run, name, cluster, free=model.priors)[0]
        theta = m.theta_from({**start_values(m), **values})
        if not m.log_prob(theta) > -math.inf:
            raise ValueError(f"the {stage} MAP does not reproduce the observed image "
                             f"configuration under the {' + '.join(_names(name))} likelihood; "
                             f"use start='search' or give start positions")
        res = find_map(m, nstart=0, x0=theta, seed=seed)
        values, stage = dict(zip(m.param_names, res.theta)), " + ".join(_names(name))
    return res


def model_mass(model_file: ModelFile) -> Any:
    """The mass model of a model file: the fixed components of its cluster (the Table 1 halos
    and the seeded members, :func:`curling.clusters.mass_model`), the free ones at their
    starting values.

    Parameters
    ----------
    model_file : ModelFile

    Returns
    -------
    MassModel
    """
    from .clusters.spec import mass_model
    mf = model_file
    m = mass_model(mf.cluster, seed=mf.seed, ellipticity=mf.ellipticity)
    start = {k: v for k, v in mf.start.items() if k.partition(".")[0] in m.names}
    return m.replace(start) if start else m


def write_model_par(run: str | os.PathLike | RunDir) -> list[str]:
    """Write the Lenstool reading of a run directory's model file: ``DIR/model.par`` (the
    mass model at its starting values, the priors as ``limit`` / ``cosmolimit`` blocks,
    ``multfile`` the catalogue ``images.cat``) and its member catalogue
    ``DIR/model_members.cat`` (:func:`curling.io.write_par`).

    Parameters
    ----------
    run : str, path or RunDir

    Returns
    -------
    list of str
        The paths written.
    """
    from .clusters.spec import spec
    from .io.par_writer import write_par
    run = run if isinstance(run, RunDir) else RunDir(run)
    mf = run.model_file()
    images = run.data()["images"]
    model = Model(model_mass(mf), ("image_plane", {"images": images}), free=mf.priors())
    s = spec(mf.cluster)
    par = os.path.join(run.path, "model.par")
    write_par(par, model, mf.start, reference=(s.ra, s.dec), images_file="images.cat")
    return [par, os.path.join(run.path, "model_members.cat")]


def _search_start(run, model, likelihood, seed, cluster, out, options=None):
    """The staged blind search (curling.search) with the presearch chain the fit's likelihoods
    declare (:func:`_presearch_names`)."""
    from .search import search
    mf = cluster if isinstance(cluster, ModelFile) else run.model_file()
    chain = [build_model(run, n, mf, free=_presearch_free(model, n, mf))[0]
             for n in _presearch_names(likelihood)]
    opts = {"ftol": SEARCH_FTOL, **(options or {})}
    return search(model, presearch=chain or None, seed=seed, out=out, **opts)


def _presearch_free(model, name, mf):
    """The free parameters of the presearch likelihood ``name`` in a blind start of ``model``:
    those of the fit that the presearch frees by default; the others are fixed where the fit
    fixes them (e.g. Omega_m and w in a time-delay fit: a presearch that varied them would
    climb to a point where the halo compensates for a cosmology the fit does not have); the
    presearch's own defaults (None) when they share none."""
    own = _default_free([plugins.likelihood_class(name)], mf)
    return {k: v for k, v in model.priors.items() if k in own} or None


def _presearch_names(likelihood: str | list[str]) -> list[str]:
    """The presearch likelihoods of a blind start (cheapest first): the union, in order, of the
    ``presearch`` declared by the fit's likelihood classes (``"source_plane"`` for a class that
    declares none), less the fit's own likelihoods.

    Parameters
    ----------
    likelihood : str or list of str
        The fit's likelihood plugin name(s).

    Returns
    -------
    list of str
        Empty when the fit's likelihood is its own presearch (the source plane).
    """
    names = _names(likelihood)
    out = []
    for n in names:
        for p in getattr(plugins.likelihood_class(n), "presearch", (PRESEARCH,)):
            if p not in out and p not in names:
                out.append(p)
    if not out and names != [PRESEARCH]:
        out = [PRESEARCH]
    return out


def _names(likelihood):
    return [likelihood] if isinstance(likelihood, str) else list(likelihood)


def _jsonable(v):
    if isinstance(v, (np.integer, np.floating)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)
