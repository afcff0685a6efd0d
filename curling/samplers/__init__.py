"""The built-in sampler plugins (registered under the entry-point group ``curling.samplers``).

- :class:`~curling.samplers.emcee.EmceeSampler` (``"emcee"``): affine-invariant ensemble MCMC
  with atomic HDF5 checkpoints and exact resume.
- :class:`~curling.samplers.dynesty.DynestySampler` (``"dynesty"``): static nested sampling,
  evidence and weighted samples, dynesty's own checkpoint file.

The classes are imported lazily (``curling.samplers.EmceeSampler`` imports emcee on first use).
"""
__all__ = ["EmceeSampler", "DynestySampler", "Sampler"]

_WHERE = {"EmceeSampler": ".emcee", "DynestySampler": ".dynesty", "Sampler": ".base"}


def __getattr__(name):
    if name in _WHERE:
        import importlib
        return getattr(importlib.import_module(_WHERE[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
