"""The immutable record of a sampling run, saved without pickle.

:class:`Results` holds the posterior samples of one run (emcee: the chain after burn-in and
thinning; dynesty: the weighted dead and live points), their log-probabilities and
log-likelihoods, the evidence (nested sampling), the sampler's name and settings and its
convergence diagnostics. Everything else (best fit, medians, quantiles, random draws, tables,
plots, ArviZ and Lenstool exports) is computed from those fields.

Files: :meth:`Results.save` writes HDF5 (``.h5``/``.hdf5``, via h5py) or ``.npz``; both hold
the arrays plus one JSON document of metadata with ``format = "curling.results"`` and a
``format_version`` (:data:`FORMAT_VERSION`). Writes are atomic (temporary file, then
``os.replace``). :meth:`Results.load` reads both, never unpickling anything.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._corner_simple import weighted_quantile
from ._files import atomic_write
from ._version import __version__
from .convergence import ConvergenceWarning, convergence_diagnostics, convergence_verdict

__all__ = ["Results", "FORMAT_VERSION", "weighted_quantile", "ConvergenceWarning",
           "convergence_diagnostics", "convergence_verdict"]

FORMAT = "curling.results"
FORMAT_VERSION = 1


def _readonly(a, dtype=float, ndim=None, name="array"):
    if a is None:
        return None
    arr = np.array(a, dtype=dtype, copy=True)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"Results: {name} must be {ndim}-D, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else repr(v)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return repr(obj)


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Results:
    """Posterior samples and diagnostics of one sampling run (immutable).

    Attributes
    ----------
    param_names : tuple of str
        Names of the columns of ``samples`` (``"<component>.<param>"``).
    samples : ndarray, shape (n, ndim)
        Posterior samples in the parameters' own units (emcee: step-major flattening of
        ``chain``).
    log_prob : ndarray, shape (n,)
        ``log_prior + log_likelihood`` at each sample.
    log_likelihood : ndarray, shape (n,)
        ln L at each sample, with the likelihoods' normalisation (Lenstool's ``ln(Lhood)``
        ``= -0.5 (chi2 + lhood0)``; usually negative).
    sampler : str
        Name of the sampler plugin ("emcee", "dynesty", ...).
    settings : dict
        The sampler's options (JSON-able), including the seed actually used.
    diagnostics : dict
        emcee: ``tau`` (integrated autocorrelation time per parameter, in steps), ``ess``
        (effective sample size per parameter), ``acceptance_fraction`` (per walker),
        ``n_tau`` (post-burn steps / max tau); dynesty: ``ess`` (Kish, from the weights),
        ``niter``, ``ncall``, ``efficiency``.
    weights : ndarray, shape (n,), or None
        Importance weights summing to 1 (nested sampling); None means equal weights.
    log_evidence, log_evidence_err : float or None
        ln Z and its error (nested sampling).
    chain : ndarray, shape (nsteps, nwalkers, ndim), or None
        The kept part of an MCMC chain (after burn-in and thinning).
    fingerprint : str
        The model's fingerprint.
    chi2_values : ndarray, shape (n,), or None
        The positive chi2 (sum of squared normalised residuals, Lenstool's ``Chi2``) at each
        sample, when known (:func:`curling.model_eval.attach_chi2`, :meth:`with_chi2`;
        ``curling fit model.par`` fills it); read it as :attr:`chi2`.
    """

    param_names: tuple[str, ...]
    samples: np.ndarray
    log_prob: np.ndarray
    log_likelihood: np.ndarray
    sampler: str = "unknown"
    settings: dict[str, Any] = dataclasses.field(default_factory=dict)
    diagnostics: dict[str, Any] = dataclasses.field(default_factory=dict)
    weights: np.ndarray | None = None
    log_evidence: float | None = None
    log_evidence_err: float | None = None
    chain: np.ndarray | None = None
    fingerprint: str = ""
    chi2_values: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = object.__setattr__
        names = tuple(str(n) for n in self.param_names)
        s(self, "param_names", names)
        samples = _readonly(self.samples, ndim=2, name="samples")
        n, ndim = samples.shape
        if ndim != len(names):
            raise ValueError(f"Results: samples have {ndim} columns but param_names has "
                             f"{len(names)} names {list(names)}")
        if n < 1:
            raise ValueError("Results: there must be at least one sample")
        s(self, "samples", samples)
        for name in ("log_prob", "log_likelihood", "weights", "chi2_values"):
            arr = _readonly(getattr(self, name), ndim=1, name=name)
            if arr is not None and arr.shape[0] != n:
                raise ValueError(f"Results: {name} has {arr.shape[0]} values for {n} samples")
            s(self, name, arr)
        if self.weights is not None:
            w = np.array(self.weights)
            if not (np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() > 0):
                raise ValueError("Results: weights must be finite, >= 0 and not all zero")
            w = w / w.sum()
            w.flags.writeable = False
            s(self, "weights", w)
        chain = _readonly(self.chain, ndim=3, name="chain")
        if chain is not None and chain.shape[0] * chain.shape[1] != n:
            raise ValueError(f"Results: chain of shape {chain.shape} does not match {n} samples")
        s(self, "chain", chain)
        for name in ("log_evidence", "log_evidence_err"):
            v = getattr(self, name)
            s(self, name, None if v is None else float(v))
        s(self, "settings", json.loads(json.dumps(_jsonable(dict(self.settings)))))
        s(self, "diagnostics", json.loads(json.dumps(_jsonable(dict(self.diagnostics)))))
        s(self, "sampler", str(self.sampler))
        s(self, "fingerprint", str(self.fingerprint))

    # -- sizes and simple derived quantities ---------------------------------------------------
    @property
    def ndim(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

    def __len__(self) -> int:
        return self.samples.shape[0]

    def __repr__(self) -> str:
        ev = "" if self.log_evidence is None else \
            f", ln Z = {self.log_evidence:.3f} +- {self.log_evidence_err or 0:.3f}"
        return (f"Results({self.sampler}: {len(self)} samples of {list(self.param_names)}"
                f"{ev})")

    def replace(self, **changes: Any) -> Results:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def chi2(self) -> np.ndarray:
        """The positive chi2 per sample (ndarray): the sum of the squared normalised residuals,
        without the likelihood's normalisation (``-2 ln L = chi2 + lhood0``).

        Raises
        ------
        ValueError
            When these Results do not hold it (``chi2_values`` is None): compute it with
            :func:`curling.model_eval.attach_chi2` (``results = attach_chi2(results, model)``).
        """
        if self.chi2_values is None:
            raise ValueError("these Results hold no chi2 (only ln L, which includes the "
                             "likelihood's normalisation): use curling.model_eval.attach_chi2("
                             "results, model) to compute the positive chi2 of every sample, or "
                             "-2 * results.log_likelihood for -2 ln L")
        return self.chi2_values

    def with_chi2(self, chi2: Any) -> Results:
        """A copy holding the positive chi2 of every sample (:attr:`chi2`).

        Parameters
        ----------
        chi2 : array-like, shape (n,)
            The chi2 of each sample (>= 0; ``inf`` allowed where ln L is ``-inf``), e.g. from
            :func:`curling.model_eval.attach_chi2` (``results = attach_chi2(results, model)``),
            which evaluates each distinct sample once.
        """
        c = np.asarray(chi2, dtype=float).reshape(-1)
        if c.shape != (len(self),):
            raise ValueError(f"with_chi2: chi2 must have one value per sample ({len(self)}), got "
                             f"shape {np.shape(chi2)}")
        if np.isnan(c).any() or (c < 0).any():
            raise ValueError("with_chi2: chi2 must be >= 0 (inf allowed), got "
                             f"{c[np.isnan(c) | (c < 0)][:5].tolist()}")
        return self.replace(chi2_values=c)

    def _index(self, name):
        try:
            return self.param_names.index(name)
        except ValueError:
            raise KeyError(f"no parameter {name!r}; the parameters are "
                           f"{list(self.param_names)}") from None

    def __getitem__(self, name: str) -> np.ndarray:
        """The samples of one parameter by name."""
        return self.samples[:, self._index(name)]

    @property
    def best_index(self) -> int:
        """Index of the maximum-likelihood (minimum-chi2) sample."""
        ll = np.where(np.isnan(self.log_likelihood), -np.inf, self.log_likelihood)
        return int(np.argmax(ll))

    @property
    def best_theta(self) -> np.ndarray:
        """The maximum-likelihood (minimum-chi2) sample (ndarray)."""
        return self.samples[self.best_index].copy()

    @property
    def best_fit(self) -> dict[str, float]:
        """The maximum-likelihood (minimum-chi2) sample as a dict name -> value."""
        return dict(zip(self.param_names, self.best_theta.tolist()))

    @property
    def median_theta(self) -> np.ndarray:
        """The posterior medians (ndarray; weighted for nested sampling)."""
        return self.quantiles(0.5)[0]

    @property
    def median(self) -> dict[str, float]:
        """The posterior medians as a dict name -> value."""
        return dict(zip(self.param_names, self.median_theta.tolist()))

    def quantiles(self, q: float | Sequence[float]) -> np.ndarray:
        """Posterior quantiles, shape (len(q), ndim) (weighted for nested sampling)."""
        q = np.atleast_1d(np.asarray(q, dtype=float))
        if np.any((q < 0) | (q > 1)):
            raise ValueError(f"quantiles: q must lie in [0, 1], got {q.tolist()}")
        return np.stack([weighted_quantile(self.samples[:, j], q, self.weights)
                         for j in range(self.ndim)], axis=1)

    def mean(self) -> np.ndarray:
        """Posterior means (ndarray)."""
        return np.average(self.samples, axis=0, weights=self.weights)

    def std(self) -> np.ndarray:
        """Posterior standard deviations (ndarray)."""
        m = self.mean()
        return np.sqrt(np.average((self.samples - m) ** 2, axis=0, weights=self.weights))

    def cov(self) -> np.ndarray:
        """Posterior covariance matrix (ndarray, ndim x ndim)."""
        return np.atleast_2d(np.cov(self.samples, rowvar=False, aweights=self.weights))

    @property
    def ess(self) -> np.ndarray:
        """Effective sample size per parameter (emcee: N / tau; dynesty: Kish's from the
        weights; equal weights without diagnostics: the number of samples)."""
        e = self.diagnostics.get("ess")
        if e is not None:
            return np.broadcast_to(np.asarray(e, dtype=float), (self.ndim,)).copy()
        if self.weights is not None:
            k = 1.0 / np.sum(self.weights ** 2)
            return np.full(self.ndim, k)
        return np.full(self.ndim, float(len(self)))

    @property
    def autocorr_time(self) -> np.ndarray | None:
        """Integrated autocorrelation time per parameter, in steps (MCMC), or None."""
        t = self.diagnostics.get("tau")
        return None if t is None else np.asarray(t, dtype=float)

    @property
    def converged(self) -> bool | None:
        """The sampler's convergence verdict (emcee: :func:`convergence_verdict`; dynesty:
        stopped by ``dlogz``), None when the sampler gives none."""
        c = self.diagnostics.get("converged")
        return None if c is None else bool(c)

    @property
    def verdict(self) -> str:
        """The convergence verdict as a sentence ("converged: ..." or "unconverged: ...")."""
        return str(self.diagnostics.get("verdict", "no convergence verdict recorded"))

    @property
    def acceptance_fraction(self) -> np.ndarray | None:
        """Acceptance fraction per walker (MCMC), or None."""
        a = self.diagnostics.get("acceptance_fraction")
        return None if a is None else np.asarray(a, dtype=float)

    # -- draws ----------------------------------------------------------------------------------
    def draw(self, n: int, seed: Any = None) -> np.ndarray:
        """``n`` random posterior draws, shape (n, ndim).

        Equal-weight samples are drawn without replacement while ``n <= len(self)``, with
        replacement beyond; weighted samples (nested sampling) are drawn with replacement with
        probabilities ``weights``.

        Parameters
        ----------
        n : int
            Number of draws (>= 1), e.g. 2000 realisations for the mass profile.
        seed : int or numpy Generator, optional
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"draw: n must be an int >= 1, got {n!r}")
        rng = np.random.default_rng(seed)
        if self.weights is None:
            idx = rng.choice(len(self), size=int(n), replace=n > len(self))
        else:
            idx = rng.choice(len(self), size=int(n), replace=True, p=self.weights)
        return self.samples[idx].copy()

    def equal_weight_samples(self, seed: Any = None) -> np.ndarray:
        """Samples with equal weights (dynesty: systematic resampling; MCMC: the samples)."""
        if self.weights is None:
            return self.samples.copy()
        rng = np.random.default_rng(seed)
        n = len(self)
        positions = (rng.random() + np.arange(n)) / n
        idx = np.searchsorted(np.cumsum(self.weights), positions)
        return self.samples[np.minimum(idx, n - 1)].copy()

    # -- tables ---------------------------------------------------------------------------------
    def summary(self, as_table: bool = True, truths: Any = None, units: Any = None) -> Any:
        """Per-parameter table: median, 16/84 and 2.5/97.5 percentiles, mean, std, the
        maximum-likelihood value, tau (MCMC) and ESS.

        Parameters
        ----------
        as_table : bool
            An astropy Table (default) or a list of dicts.
        truths : mapping name -> float, optional
            Input values (e.g. of a mock cluster) to print next to the medians with the pull
            ``(median - input) / sigma``; only for display, never used by a fit.
        units : mapping name -> str, optional
            Units of the parameters (default: from their names, see
            :func:`curling.tables.param_unit`).

        Returns
        -------
        astropy.table.Table (or a list of dicts with ``as_table=False``)
            ``print()`` of the table gives aligned columns with units, the digits chosen from
            each posterior's width (:func:`curling.tables.posterior_table`).
        """
        q = self.quantiles([0.5, 0.16, 0.84, 0.025, 0.975])
        mean, std, best, ess = self.mean(), self.std(), self.best_theta, self.ess
        tau = self.autocorr_time
        rows = []
        for j, name in enumerate(self.param_names):
            rows.append({"param": name, "median": q[0, j], "p16": q[1, j], "p84": q[2, j],
                         "p2.5": q[3, j], "p97.5": q[4, j], "mean": mean[j], "std": std[j],
                         "best": best[j], "tau": np.nan if tau is None else tau[j],
                         "ess": ess[j]})
        if not as_table:
            return rows
        from .tables import summary_table
        t = summary_table(rows, truths=truths, units=units)
        t.meta["sampler"] = self.sampler
        t.meta["lnL_best"] = float(self.log_likelihood[self.best_index])
        if self.chi2_values is not None:
            t.meta["chi2_best"] = float(self.chi2_values[self.best_index])
        t.meta["verdict"] = self.verdict
        if self.log_evidence is not None:
            t.meta["log_evidence"] = self.log_evidence
        return t

    # -- files ----------------------------------------------------------------------------------
    def _meta(self):
        return {"format": FORMAT, "format_version": FORMAT_VERSION,
                "curling_version": __version__, "param_names": list(self.param_names),
                "sampler": self.sampler, "settings": self.settings,
                "diagnostics": self.diagnostics, "log_evidence": self.log_evidence,
                "log_evidence_err": self.log_evidence_err, "fingerprint": self.fingerprint}

    def _arrays(self):
        out = {"samples": self.samples, "log_prob": self.log_prob,
               "log_likelihood": self.log_likelihood}
        if self.weights is not None:
            out["weights"] = self.weights
        if self.chain is not None:
            out["chain"] = self.chain
        if self.chi2_values is not None:
            out["chi2"] = self.chi2_values
        return out

    def save(self, path: str | os.PathLike) -> str:
        """Save to ``path`` (``.h5``/``.hdf5``: HDF5; ``.npz``: NumPy zip), atomically.

        The file holds the arrays (samples, log_prob, log_likelihood, and weights/chain when
        present) and a JSON metadata document (attribute ``meta`` in HDF5, array ``__meta__``
        in npz) with ``format``, ``format_version``, param_names, sampler, settings,
        diagnostics, evidence and fingerprint. No pickle.
        """
        path = os.fspath(path)
        kind = _kind(path)
        meta = json.dumps(self._meta())
        arrays = self._arrays()
        if kind == "npz":
            def write(tmp):
                with open(tmp, "wb") as f:
                    np.savez(f, __meta__=np.array(meta), **arrays)
        else:
            def write(tmp):
                import h5py
                with h5py.File(tmp, "w") as f:
                    f.attrs["meta"] = meta
                    for k, v in arrays.items():
                        f.create_dataset(k, data=v, compression="gzip" if v.size > 4096
                                         else None)
        with atomic_write(path, makedirs=True) as tmp:
            write(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Results:
        """Read a file written by :meth:`save` (HDF5 or npz; never unpickles)."""
        path = os.fspath(path)
        kind = _kind(path)
        if kind == "npz":
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                arrays = {k: z[k] for k in z.files if k != "__meta__"}
        else:
            import h5py
            with h5py.File(path, "r") as f:
                if "meta" not in f.attrs:
                    raise ValueError(f"{path} is not a curling Results file (no 'meta' "
                                     f"attribute)")
                meta = json.loads(f.attrs["meta"])
                arrays = {k: f[k][()] for k in f.keys()}
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path} is not a curling Results file (format "
                             f"{meta.get('format')!r}, expected {FORMAT!r})")
        if meta.get("format_version", 0) > FORMAT_VERSION:
            raise ValueError(f"{path} has Results format version {meta['format_version']}; "
                             f"this curling reads up to {FORMAT_VERSION}: upgrade curling")
        return cls(param_names=tuple(meta["param_names"]), samples=arrays["samples"],
                   log_prob=arrays["log_prob"], log_likelihood=arrays["log_likelihood"],
                   weights=arrays.get("weights"), chain=arrays.get("chain"),
                   chi2_values=arrays.get("chi2"),
                   sampler=meta["sampler"], settings=meta["settings"],
                   diagnostics=meta["diagnostics"], log_evidence=meta["log_evidence"],
                   log_evidence_err=meta["log_evidence_err"], fingerprint=meta["fingerprint"])

    def write_bayes_dat(self, path: str | os.PathLike) -> str:
        """Write a Lenstool-style ``bayes.dat``.

        Format (text)::

            #Nsample
            #ln(Lhood)
            #<param name 1>
            ...
            #<param name ndim>
            <index> <lnL> <value 1> ... <value ndim> [<chi2>]
            ...

        one row per sample, the index counting from 1; values in the parameters' own units
        (curling names, e.g. ``halo1.sigma`` in km/s); a last column ``#Chi2`` (the positive
        chi2, as Lenstool's) when the Results hold it (:attr:`chi2`). Weighted samples
        (nested sampling) are first resampled to equal weights (seed 0). Written atomically.
        """
        chi2 = self.chi2_values
        if self.weights is None:
            samples, lnl = self.samples, self.log_likelihood
        else:
            rng = np.random.default_rng(0)
            n = len(self)
            idx = np.searchsorted(np.cumsum(self.weights), (rng.random() + np.arange(n)) / n)
            idx = np.minimum(idx, n - 1)
            samples, lnl = self.samples[idx], self.log_likelihood[idx]
            chi2 = None if chi2 is None else chi2[idx]
        names = ["#Nsample", "#ln(Lhood)"] + [f"#{n}" for n in self.param_names]
        cols = [np.arange(1, len(samples) + 1), lnl, samples]
        fmt = ["%d", "%.10g"] + ["%.10g"] * self.ndim
        if chi2 is not None:
            names.append("#Chi2")
            cols.append(chi2)
            fmt.append("%.10g")
        header = "\n".join(names)
        table = np.column_stack(cols)

        def write(tmp):
            np.savetxt(tmp, table, fmt=fmt, header=header, comments="")
        with atomic_write(path, makedirs=True) as tmp:
            write(tmp)
        return os.fspath(path)

    # -- plots and exports ----------------------------------------------------------------------
    def corner(self, path: str | os.PathLike | None = None, truths: Any = None) -> Any:
        """A corner plot of the posterior: the ``corner`` package (a dependency of curling), or a
        built-in matplotlib version if it is missing (histograms with the 16/50/84% quantiles,
        68/95% contours, truth lines). Saved to ``path`` when given. Returns the figure.

        Parameters
        ----------
        path : str, optional
        truths : sequence of float or dict name -> value, optional
        """
        if isinstance(truths, dict):
            truths = [truths.get(n, np.nan) for n in self.param_names]
        try:
            import corner as corner_pkg
        except ImportError:
            corner_pkg = None
        if corner_pkg is not None:
            fig = corner_pkg.corner(self.samples, weights=self.weights,
                                    labels=list(self.param_names), truths=truths,
                                    quantiles=[0.16, 0.5, 0.84])
        else:
            fig = self._corner_fallback(truths)
        if path is not None:
            fig.savefig(path, dpi=100)
        return fig

    def _corner_fallback(self, truths):
        # the built-in engine (curling._corner_simple), used when the corner package is missing
        from ._corner_simple import simple_corner
        return simple_corner(self.samples, self.weights, self.param_names, truths)

    def to_arviz(self, seed: Any = 0) -> Any:
        """An ArviZ object of the posterior (requires ``arviz``).

        MCMC: the kept chain as (chain = walker, draw = step), ``lp`` (log_prob) in
        ``sample_stats`` and the total ln L as ``lnL`` in the ``log_likelihood`` group. Nested
        sampling: the samples resampled to equal weights as one chain. arviz < 1 returns
        ``InferenceData``; arviz >= 1 a ``DataTree``.
        """
        try:
            import arviz as az
        except ImportError as exc:
            raise ImportError("to_arviz needs arviz (pip install arviz)") from exc
        if self.chain is not None:
            nsteps, nwalkers, _ = self.chain.shape
            post = {n: self.chain[:, :, j].T for j, n in enumerate(self.param_names)}
            stats = {"lp": self.log_prob.reshape(nsteps, nwalkers).T}
            lnl = {"lnL": self.log_likelihood.reshape(nsteps, nwalkers).T}
        else:
            if self.weights is None:
                idx = np.arange(len(self))
            else:
                rng = np.random.default_rng(seed)
                n = len(self)
                idx = np.minimum(np.searchsorted(np.cumsum(self.weights),
                                                 (rng.random() + np.arange(n)) / n), n - 1)
            post = {n: self.samples[idx, j][None, :] for j, n in enumerate(self.param_names)}
            stats = {"lp": self.log_prob[idx][None, :]}
            lnl = {"lnL": self.log_likelihood[idx][None, :]}
        attrs = {"sampler": self.sampler}
        major = int(str(az.__version__).split(".")[0])
        if major >= 1:
            return az.from_dict({"posterior": post, "sample_stats": stats,
                                 "log_likelihood": lnl})
        return az.from_dict(posterior=post, sample_stats=stats, log_likelihood=lnl,
                            attrs=attrs)


def _kind(path):
    low = path.lower()
    if low.endswith(".npz"):
        return "npz"
    if low.endswith((".h5", ".hdf5", ".hdf")):
        return "hdf5"
    raise ValueError(f"Results file {path!r}: use a name ending in .h5/.hdf5 (HDF5) or .npz")
