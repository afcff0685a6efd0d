"""The fast render's radial profile tables (compiled, rebuilt per call with free sources):
against the NumPy definitions and, independently, against the profile's own derivatives."""
import math

import numpy as np
import pytest

from curling import Sersic
from curling.likelihoods._fast_render import curvature_table, source_tables
from curling.sources import SersicPack

N = 512


def _sources():
    base = Sersic(x=0.1, y=-0.2, z=2.0, mag=24.0, r_eff=0.4, n=2.5, q=0.7, phi=30.0)
    return [base.replace(n=v) for v in (0.6, 1.0, 2.5, 4.0, 6.0)]


@pytest.mark.parametrize("core", [0.0, 0.05])
@pytest.mark.parametrize("truncation", [1e-8, 0.0])
def test_compiled_tables_equal_the_numpy_definitions(core, truncation):
    p = SersicPack.from_sources(_sources(), truncation=truncation, core=core)
    rmax, table, gsup, rtrunc = p.radial_tables(N)
    hsup = curvature_table(p, rmax, N)
    got = source_tables(p, N)
    for ref, val in zip((rmax, table, gsup, rtrunc, hsup), got):
        fin = np.isfinite(ref)
        assert np.array_equal(fin, np.isfinite(val))
        np.testing.assert_allclose(val[fin], ref[fin], rtol=1e-12, atol=0)
    assert np.array_equal(got[5], np.where(np.isfinite(rtrunc), truncation * p.i_e, 0.0))


@pytest.mark.parametrize("core", [0.0, 0.05])
def test_tables_bound_the_profile_and_its_derivatives(core):
    """At every node, ``gsup`` and ``hsup`` bound |I'| and |I''| + |I'|/R of the profile at
    every radius beyond it (derivatives by central differences on a fine grid), and the table
    is the profile at the node."""
    p = SersicPack.from_sources(_sources(), truncation=1e-8, core=core)
    rmax, table, gsup, rtrunc, hsup, _ = source_tables(p, N)
    for k, s in enumerate(p.sources):
        amp, b, re, n = p.amp[k], p.b[k], s.r_eff, s.n
        c0, c1 = p.cap0[k], p.cap1[k]

        def prof(R):
            ser = amp * np.exp(-b * (R / re) ** (1.0 / n))
            return np.where(R < core, c0 + c1 * (1.0 - (R / core) ** 2), ser) if core > 0 else ser

        R = np.geomspace(1e-4, rtrunc[k] * 0.999, 20000)
        h = 1e-4 * R  # (truncation error ~1e-8 relative; smaller steps are rounding-limited)
        d1 = (prof(R + h) - prof(R - h)) / (2 * h)
        d2 = (prof(R + h) - 2 * prof(R) + prof(R - h)) / h ** 2
        nodes = rmax[k] * (np.arange(N + 1) / N) ** 2
        np.testing.assert_allclose(table[k], prof(nodes), rtol=1e-12)
        # the sup over R >= R_i, i.e. a reversed running maximum
        smooth = np.abs(R - core) > 1e-3 if core > 0 else np.ones(R.size, bool)
        g_run = np.maximum.accumulate(np.where(smooth, np.abs(d1), 0)[::-1])[::-1]
        # the Hessian scale: |I''| + |I'|/R on the Sersic part; on the cap (a paraboloid in the
        # elliptical radius) the Hessian is exactly -2 cap1 / core^2 diag(1, 1/q^2)
        hh = np.abs(d2) + np.abs(d1) / R
        if core > 0:
            hh = np.where(R < core, 2.0 * c1 / core ** 2, hh)
        h_run = np.maximum.accumulate(np.where(smooth, hh, 0)[::-1])[::-1]
        at = np.searchsorted(R, nodes)
        ok = at < R.size
        assert np.all(gsup[k][ok] * (1 + 1e-6) >= g_run[at[ok]])
        if n >= 1.0:
            assert np.all(hsup[k][ok] * (1 + 1e-5) >= h_run[at[ok]])
        else:
            assert np.all(np.isinf(hsup[k]))
        # not vacuous: the slope bound is attained within a factor 2 somewhere past the core
        assert np.any(gsup[k][ok] <= 2.0 * g_run[at[ok]] + 1e-300)
    assert math.isfinite(rmax[0])
