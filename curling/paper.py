"""The published numbers of the paper, for comparison on the report's figures and tables.

All values from Xie, Shan, Li et al. 2024, CURLING I (Sect. 4 and Figs. 7 and 8): the A2744-like
mock cluster modelled with point images and with the pixelated likelihood, the stacked point
cosmology of the four mock clusters, the run times and the sampler setting. They come from one
random realisation each, so compare the pattern (pixelated below point), not the digits.
"""
from __future__ import annotations

__all__ = ["REFERENCE", "MAGNIFICATION_BIAS", "COSMOLOGY", "RUN_TIME_HOURS", "EMCEE_SETTING",
           "as_dict"]

#: the reference to cite next to these numbers
REFERENCE = "Xie, Shan, Li et al. 2024, CURLING I"

#: relative magnification bias |median(mu_best) - median(mu_fid)| / median(mu_fid) of the
#: minimum-chi2 model in the 0.1 dex bin centred on |mu_fid| (dimensionless), at z_s = 10
#: (paper Sect. 4, Fig. 7): ``{kind: {mu: bias}}``
MAGNIFICATION_BIAS = {
    "point": {10.0: 0.005, 1000.0: 0.4624},
    "pixelated": {10.0: 0.0007, 1000.0: 0.0009},
}

#: (Omega_m, w) constraints (paper Sect. 4, Fig. 8): the stacked point-model posterior of the four
#: mock clusters (median and 68% half width) and the medians of the pixelated A2744-like model
#: (no width quoted; ``None``). Both dimensionless.
COSMOLOGY = {
    "stacked point": {"omega_m": (0.28, 0.04), "w": (-0.97, 0.16)},
    "pixelated": {"omega_m": (0.30, None), "w": (-1.0, None)},
}

#: wall-clock run times of the A2744-like model in the paper (hours): Lenstool with point images,
#: and the pixelated model
RUN_TIME_HOURS = {"lenstool point": 9.0 + 48.0 / 60.0, "pixelated": 25.0 + 34.0 / 60.0}


#: the paper's emcee setting (Sect. 4): walkers, steps per walker (burn-in included) and the
#: steps discarded as burn-in; 10^6 likelihood calls per fit
EMCEE_SETTING = {"nwalkers": 100, "nsteps": 10000, "burn": 3000}


def as_dict():
    """The numbers of this module as one JSON-ready dict (string keys)."""
    return {"reference": REFERENCE,
            "magnification_bias": {k: {f"{mu:g}": b for mu, b in v.items()}
                                   for k, v in MAGNIFICATION_BIAS.items()},
            "cosmology": {k: {p: list(v) for p, v in d.items()} for k, d in COSMOLOGY.items()},
            "run_time_hours": dict(RUN_TIME_HOURS), "emcee_setting": dict(EMCEE_SETTING)}
