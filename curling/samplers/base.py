"""What the sampler plugins share: the model protocol check, the model fingerprint, seeds,
argument checks and atomic file writes.

A sampler plugin is a class whose constructor takes explicit keyword options (no ``**kwargs``,
so a misspelt option raises ``TypeError`` at once) and whose one required method is
``run(model) -> curling.results.Results``. ``Model.sample("emcee", nwalkers=64)`` constructs the
plugin with the options and calls ``run``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile

import numpy as np

__all__ = ["Sampler", "check_model", "model_fingerprint", "resolve_seed", "positive_int",
           "atomic_write"]

#: the methods every model must have (duck-typed protocol; see docs/sampling.md)
MODEL_METHODS = ("log_prior", "log_likelihood", "log_prob", "prior_transform")


class Sampler:
    """Base class of the built-in sampler plugins (subclassing it is optional for plugins).

    Subclasses set :attr:`name` and implement :meth:`run`. :meth:`options` returns the
    constructor's options as a JSON-able dict (recorded in ``Results.settings``).
    """

    name = "sampler"

    def run(self, model):  # pragma: no cover - abstract
        """Sample ``model`` and return a :class:`curling.results.Results`."""
        raise NotImplementedError

    def __repr__(self):
        opts = ", ".join(f"{k}={v!r}" for k, v in self._options.items())
        return f"{type(self).__name__}({opts})"


def check_model(model, need=MODEL_METHODS):
    """Raise TypeError unless ``model`` follows the sampling protocol.

    Returns
    -------
    param_names : tuple of str
    ndim : int
    """
    missing = [m for m in need if not callable(getattr(model, m, None))]
    names = getattr(model, "param_names", None)
    if missing or names is None:
        raise TypeError(
            f"the model {model!r} does not follow the sampling protocol: it lacks "
            f"{missing + ([] if names is not None else ['param_names'])}; a model needs "
            f"param_names, ndim and the methods {list(need)} (see docs/sampling.md)")
    names = tuple(str(n) for n in names)
    ndim = int(getattr(model, "ndim", len(names)))
    if ndim != len(names) or ndim < 1:
        raise ValueError(f"model.ndim = {ndim} but model.param_names has {len(names)} names "
                         f"{list(names)}; they must agree and be >= 1")
    return names, ndim


def model_fingerprint(model):
    """A string identifying the model, used to refuse checkpoints of another model.

    ``model.fingerprint()`` when the model has one; otherwise a SHA-256 of the parameter names
    and of ``log_prob`` at five fixed points of the unit cube mapped by ``prior_transform``
    (so a model with other data, priors or likelihood options gets another fingerprint).
    """
    fp = getattr(model, "fingerprint", None)
    if callable(fp):
        return str(fp())
    names, ndim = check_model(model)
    h = hashlib.sha256(json.dumps(list(names)).encode())
    u_points = np.random.default_rng(20240601).uniform(0.2, 0.8, size=(5, ndim))
    for u in u_points:
        theta = np.asarray(model.prior_transform(u), dtype=float)
        with np.errstate(all="ignore"):
            lp = float(model.log_prob(theta))
        h.update(np.asarray(theta, dtype="<f8").tobytes())
        h.update(repr(round(lp, 9) if math.isfinite(lp) else lp).encode())
    return "sha256:" + h.hexdigest()


def resolve_seed(seed, owner):
    """The seed actually used: ``seed`` itself (a non-negative int), or fresh entropy when
    ``seed`` is None (recorded in the results so the run can be repeated)."""
    if seed is None:
        return int(np.random.SeedSequence().entropy)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{owner}: seed must be a non-negative int or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"{owner}: seed must be a non-negative int or None, got {seed}")
    return int(seed)


def positive_int(name, value, owner, minimum=1, allow_none=False):
    """``value`` as an int >= ``minimum`` (TypeError/ValueError naming the argument)."""
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{owner}: {name} must be an int >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{owner}: {name} must be an int >= {minimum}, got {value}")
    return int(value)


def atomic_write(path, write):
    """Write a file atomically: ``write(tmp_path)`` into a temporary file in the same folder,
    flush it to disk, then ``os.replace`` it onto ``path``. A crash leaves either the old file
    or the new one, never a partial file."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


class MapPool:
    """The ``pool`` handed to emcee and dynesty: a ``map`` returning a list, and the pool's
    ``size`` (dynesty's queue size; None for emcee)."""

    def __init__(self, mapper, size=None):
        self._mapper = mapper
        self.size = size

    def map(self, f, it):
        return list(self._mapper(f, it))
