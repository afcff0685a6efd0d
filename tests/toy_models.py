"""Toy models following the sampling protocol (param_names, ndim, log_prior, log_likelihood,
log_prob, prior_transform), for the sampler, results and MPI tests.

Module-level classes so that they pickle by reference into process and MPI pools.
"""
import math
import time

import numpy as np


class Gauss2D:
    """A correlated 2-D Gaussian likelihood (normalised) with uniform priors on a box.

    The posterior is the Gaussian itself (the box is wide), and the evidence is
    ``1 / box area`` (``ln Z = -ln((hi - lo)**2)``).
    """

    param_names = ("a", "b")
    ndim = 2

    def __init__(self, mean=(1.0, -2.0), sd=(1.0, 2.0), rho=0.6, lo=-10.0, hi=10.0):
        self.mean = np.array(mean, float)
        self.sd = np.array(sd, float)
        self.rho = float(rho)
        c = rho * self.sd[0] * self.sd[1]
        self.cov = np.array([[self.sd[0] ** 2, c], [c, self.sd[1] ** 2]])
        self.icov = np.linalg.inv(self.cov)
        self.lo, self.hi = float(lo), float(hi)
        self.lnorm = -0.5 * math.log(np.linalg.det(2 * math.pi * self.cov))
        self.ncall = 0

    @property
    def log_evidence(self):
        return -2 * math.log(self.hi - self.lo)

    def log_prior(self, t):
        t = np.asarray(t, float)
        if t.shape != (2,):
            raise ValueError(f"theta must have 2 values, got shape {t.shape}")
        inside = np.all((t >= self.lo) & (t <= self.hi))
        return -2 * math.log(self.hi - self.lo) if inside else -math.inf

    def log_likelihood(self, t):
        self.ncall += 1
        d = np.asarray(t, float) - self.mean
        return self.lnorm - 0.5 * float(d @ self.icov @ d)

    def log_prob(self, t):
        lp = self.log_prior(t)
        return lp if lp == -math.inf else lp + self.log_likelihood(t)

    def prior_transform(self, u):
        return self.lo + (self.hi - self.lo) * np.asarray(u, float)


class SlowGauss2D(Gauss2D):
    """Gauss2D whose likelihood busy-waits ``cost`` seconds per call (a stand-in for a lens
    likelihood, for parallel speed-up measurements)."""

    def __init__(self, cost=0.005, **kw):
        super().__init__(**kw)
        self.cost = float(cost)

    def log_likelihood(self, t):
        t_end = time.perf_counter() + self.cost
        while time.perf_counter() < t_end:
            pass
        return super().log_likelihood(t)


class WithFingerprint(Gauss2D):
    """Gauss2D with its own ``fingerprint()``."""

    def __init__(self, tag="A", **kw):
        super().__init__(**kw)
        self.tag = tag

    def fingerprint(self):
        return f"toy-{self.tag}"


#: set INTERRUPT_AT[0] = n to make Interrupting raise KeyboardInterrupt at its n-th call
INTERRUPT_AT = [None]


class Interrupting(Gauss2D):
    """Gauss2D that raises KeyboardInterrupt once its call count reaches INTERRUPT_AT[0]
    (a module global, so a pickled copy stops raising when the global is reset)."""

    def fingerprint(self):
        return "interrupting-gauss"

    def log_likelihood(self, t):
        if INTERRUPT_AT[0] is not None and self.ncall >= INTERRUPT_AT[0]:
            raise KeyboardInterrupt(f"interrupted at call {self.ncall}")
        return super().log_likelihood(t)
