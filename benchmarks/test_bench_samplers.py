"""Sampler benchmarks.

Group ``sampler-overhead``: the same number of ``log_prob`` evaluations (16 walkers x 200 steps)
done by calling the toy model directly (baseline row), by the emcee plugin and by emcee itself;
``extra_info["overhead_us_per_call"]`` is the plugin's time per call minus the baseline's.

Group ``de-step``: the cost of one step of 24 walkers on a batched 9-D Gaussian (one vectorised
call per sub-ensemble, ~1 us per walker: the moves' bookkeeping dominates, as for the compiled
source-plane likelihood). Reference row: emcee's ``EnsembleSampler`` with emcee's ``DEMove``;
``extra_info["ratio"]`` is each row's time per step over the reference's, measured in the same
run. The rows: our ``DEMove`` in emcee's sampler (the move alone), the plugin with our
``DEMove`` (the move and the plugin's step loop), emcee's 0.8 DEMove + 0.2 DESnookerMove mix in
emcee's sampler, and the plugin's ``"de"`` mix (the same mix of our moves).

Group ``parallel-5ms``: a likelihood that costs 5 ms per call (busy wait), 32 walkers x 10
steps, serial vs ``curling.parallel.pool(2, model)``; ``extra_info["speedup"]`` is measured,
not asserted (two shared cores).
"""
import os
import sys
import time
import warnings

import numpy as np
import pytest

import curling.parallel as par
from curling.results import ConvergenceWarning
from curling.samplers.emcee import EmceeSampler

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from toy_models import Gauss2D, SlowGauss2D  # noqa: E402

NW, NS = 16, 200
_points = np.random.default_rng(0).normal([1.0, -2.0], [1.0, 2.0], size=(NW * NS, 2))
_timing = {}


def _emcee_plugin(model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return EmceeSampler(nwalkers=NW, nsteps=NS, burn=0, seed=1, progress=False).run(model)


@pytest.mark.benchmark(group="sampler-overhead")
def test_direct_log_prob_baseline(benchmark):
    m = Gauss2D()

    def f():
        t0 = time.perf_counter()
        for p in _points:
            m.log_prior(p)
            m.log_likelihood(p)
        _timing["direct"] = (time.perf_counter() - t0) / len(_points)
    benchmark.pedantic(f, rounds=3, iterations=1)
    benchmark.extra_info["us_per_call"] = 1e6 * _timing["direct"]


@pytest.mark.benchmark(group="sampler-overhead")
def test_emcee_plugin(benchmark):
    m = Gauss2D()
    _emcee_plugin(m)

    def f():
        t0 = time.perf_counter()
        _emcee_plugin(m)
        _timing["plugin"] = (time.perf_counter() - t0) / (NW * NS)
    benchmark.pedantic(f, rounds=3, iterations=1)
    benchmark.extra_info["us_per_call"] = 1e6 * _timing["plugin"]
    if "direct" in _timing:
        benchmark.extra_info["overhead_us_per_call"] = 1e6 * (_timing["plugin"]
                                                              - _timing["direct"])


@pytest.mark.benchmark(group="sampler-overhead")
def test_emcee_bare(benchmark):
    import emcee
    m = Gauss2D()
    p0 = np.random.default_rng(0).normal([1.0, -2.0], 0.1, size=(NW, 2))

    def f():
        emcee.EnsembleSampler(NW, 2, m.log_prob).run_mcmc(p0, NS)
    benchmark.pedantic(f, rounds=3, iterations=1)


class _Gauss9:
    """A batched 9-D Gaussian (unit widths, correlations 0.5) on a wide box."""

    param_names = tuple(f"p{i}" for i in range(9))
    ndim = 9
    batched = True
    icov = np.linalg.inv(0.5 * np.eye(9) + 0.5)

    def log_prior(self, t):
        return 0.0 if np.all(np.abs(np.asarray(t, float)) < 50) else -np.inf

    def log_likelihood(self, t):
        t = np.asarray(t, float)
        return -0.5 * float(t @ self.icov @ t)

    def log_prob(self, t):
        return self.log_prob_batch(np.atleast_2d(t))[0][0]

    def log_prob_batch(self, t, log_likelihood=False):
        t = np.asarray(t, float)
        ll = -0.5 * np.einsum("ij,jk,ik->i", t, self.icov, t)
        lp = np.where(np.all(np.abs(t) < 50, axis=1), ll, -np.inf)
        return lp, lp

    def emcee_call(self, t):
        return self.log_prob_batch(t)[0]

    def prior_transform(self, u):
        return -50 + 100 * np.asarray(u, float)


DE_NW, DE_NS = 24, 300
_p0_9 = np.random.default_rng(1).normal(size=(DE_NW, 9))


def _emcee_de(moves):
    import emcee
    m = _Gauss9()

    def f():
        t0 = time.perf_counter()
        es = emcee.EnsembleSampler(DE_NW, 9, m.emcee_call, vectorize=True, moves=moves())
        es.run_mcmc(_p0_9, DE_NS)
        return (time.perf_counter() - t0) / DE_NS
    return f


def _plugin_de(moves):
    m = _Gauss9()

    def f():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            EmceeSampler(nwalkers=DE_NW, nsteps=DE_NS, burn=0, seed=1, progress=False,
                         start=_p0_9, moves=moves()).run(m)
        return (time.perf_counter() - t0) / DE_NS
    return f


def _de_row(benchmark, key, f):
    f()                                         # warm (imports, caches)
    out = []
    benchmark.pedantic(lambda: out.append(f()), rounds=3, iterations=1)
    _timing[key] = min(out)
    benchmark.extra_info["ms_per_step"] = 1e3 * _timing[key]
    if "de_ref" in _timing:
        benchmark.extra_info["ratio"] = _timing[key] / _timing["de_ref"]


@pytest.mark.benchmark(group="de-step")
def test_de_step_emcee_demove_reference(benchmark):
    from emcee.moves import DEMove
    _de_row(benchmark, "de_ref", _emcee_de(lambda: DEMove()))


@pytest.mark.benchmark(group="de-step")
def test_de_step_curling_demove_in_emcee(benchmark):
    from curling.samplers.moves import DEMove
    _de_row(benchmark, "de_move", _emcee_de(lambda: DEMove()))


@pytest.mark.benchmark(group="de-step")
def test_de_step_plugin_curling_demove(benchmark):
    from curling.samplers.moves import DEMove
    _de_row(benchmark, "de_plugin", _plugin_de(lambda: [(DEMove(), 1.0)]))


@pytest.mark.benchmark(group="de-step")
def test_de_step_emcee_de_mix(benchmark):
    from emcee.moves import DEMove, DESnookerMove
    _de_row(benchmark, "de_mix_emcee", _emcee_de(lambda: [(DEMove(), 0.8), (DESnookerMove(), 0.2)]))


@pytest.mark.benchmark(group="de-step")
def test_de_step_plugin_de_mix(benchmark):
    _de_row(benchmark, "de_mix_plugin", _plugin_de(lambda: "de"))


def _slow_run(model, pool=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return EmceeSampler(nwalkers=32, nsteps=10, burn=0, seed=1, progress=False,
                            pool=pool).run(model)


@pytest.mark.benchmark(group="parallel-5ms")
def test_slow_likelihood_serial(benchmark):
    m = SlowGauss2D(0.005)
    t0 = time.perf_counter()
    benchmark.pedantic(lambda: _slow_run(m), rounds=1, iterations=1)
    _timing["slow_serial"] = time.perf_counter() - t0


@pytest.mark.benchmark(group="parallel-5ms")
def test_slow_likelihood_pool2(benchmark):
    m = SlowGauss2D(0.005)
    with par.pool(2, m) as p:
        t0 = time.perf_counter()
        benchmark.pedantic(lambda: _slow_run(m, p), rounds=1, iterations=1)
        t = time.perf_counter() - t0
    if "slow_serial" in _timing:
        benchmark.extra_info["speedup"] = _timing["slow_serial"] / t
