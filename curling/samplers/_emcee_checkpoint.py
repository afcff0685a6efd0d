"""The checkpoint file of :class:`curling.samplers.emcee.EmceeSampler` (HDF5, written
atomically): the chain so far, the log probabilities, the acceptance counts, the initial state,
emcee's random state, the walkers' sampler-space coordinates, the model's fingerprint and the
chain-defining settings."""
from __future__ import annotations

import json

import numpy as np

from .._files import atomic_write
from .._version import __version__

CHECKPOINT_FORMAT = "curling.emcee-checkpoint"
#: 2: the walkers' coordinates in the sampler's space (``sampler_coords``) may be stored
CHECKPOINT_FORMAT_VERSION = 2
_OWNER = "EmceeSampler"


def write_checkpoint(path, fp, settings, it, chain, lps, lls, accepted, initial, rs, ncall=None,
                     sampler_coords=None):
    import h5py

    def write(tmp):
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = CHECKPOINT_FORMAT
            f.attrs["format_version"] = CHECKPOINT_FORMAT_VERSION
            f.attrs["curling_version"] = __version__
            f.attrs["fingerprint"] = fp
            f.attrs["settings"] = json.dumps(settings)
            f.attrs["iteration"] = int(it)
            if ncall is not None:
                f.attrs["ncall"] = int(ncall)
            f.create_dataset("chain", data=chain)
            f.create_dataset("log_prob", data=lps)
            f.create_dataset("log_likelihood", data=lls)
            f.create_dataset("accepted", data=accepted)
            if sampler_coords is not None:
                # the walkers after the last step in the sampler's space (exact resume)
                f.create_dataset("sampler_coords", data=sampler_coords)
            g = f.create_group("initial")
            for k, v in zip(("coords", "log_prob", "log_likelihood"), initial):
                g.create_dataset(k, data=v)
            r = f.create_group("random_state")
            r.attrs["kind"] = rs[0]
            r.create_dataset("key", data=np.asarray(rs[1], dtype=np.uint32))
            r.attrs["pos"] = int(rs[2])
            r.attrs["has_gauss"] = int(rs[3])
            r.attrs["cached_gaussian"] = float(rs[4])
    with atomic_write(path, makedirs=True) as tmp:
        write(tmp)


def read_checkpoint(path):
    """Read an emcee checkpoint written by :class:`EmceeSampler` (a dict of its contents)."""
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{_OWNER}: cannot read the checkpoint {path} ({exc}); delete it or "
                         f"pass resume=False") from None
    with f:
        if f.attrs.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path} is not a curling emcee checkpoint (format "
                             f"{f.attrs.get('format')!r})")
        if int(f.attrs["format_version"]) > CHECKPOINT_FORMAT_VERSION:
            raise ValueError(f"{path}: checkpoint format version {f.attrs['format_version']} is "
                             f"newer than this curling's ({CHECKPOINT_FORMAT_VERSION})")
        r = f["random_state"]
        rs = (str(r.attrs["kind"]), r["key"][()], int(r.attrs["pos"]),
              int(r.attrs["has_gauss"]), float(r.attrs["cached_gaussian"]))
        g = f["initial"]
        return {"fingerprint": str(f.attrs["fingerprint"]),
                "settings": json.loads(f.attrs["settings"]),
                "iteration": int(f.attrs["iteration"]),
                "ncall": int(f.attrs["ncall"]) if "ncall" in f.attrs else None,
                "chain": f["chain"][()], "log_prob": f["log_prob"][()],
                "log_likelihood": f["log_likelihood"][()], "accepted": f["accepted"][()],
                "sampler_coords": (f["sampler_coords"][()] if "sampler_coords" in f else None),
                "initial": (g["coords"][()], g["log_prob"][()], g["log_likelihood"][()]),
                "random_state": rs}


def check_resume(chk, fp, settings, path):
    if chk["fingerprint"] != fp:
        raise ValueError(f"{_OWNER}: the checkpoint {path} belongs to another model (fingerprint "
                         f"{chk['fingerprint']!r}, this model {fp!r}); delete it, choose another "
                         f"checkpoint file, or pass resume=False to overwrite it")
    old = chk["settings"]
    keys = list(settings) + [k for k in old if k not in settings]
    diff = {k: (old.get(k), settings.get(k)) for k in keys
            if _norm(old.get(k)) != _norm(settings.get(k))}
    if diff:
        txt = "; ".join(f"{k}: checkpoint {a!r}, now {b!r}" for k, (a, b) in diff.items())
        raise ValueError(f"{_OWNER}: the checkpoint {path} was written with other settings "
                         f"({txt}); use the same settings to resume, or resume=False to start "
                         f"afresh (nsteps, burn, thin, progress and pool may change)")


def _norm(v):
    return json.loads(json.dumps(v))
