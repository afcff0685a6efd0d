"""curling.cosmology against independent truth: astropy.cosmology (Tcmb0 = 0) and the Lenstool README.

astropy integrates 1/E(z) with scipy's QUADPACK (accurate to ~1e-14 here, checked against 25-digit
mpmath while choosing the quadrature); curling uses a fixed composite Gauss-Legendre rule in
ln(1+z). The agreement achieved is ~1e-13 relative; the tests ask for ``RTOL = 1e-10`` (SPEC 3 asks
for 1e-8).
"""
import dataclasses
import itertools
import math
import pickle

import numpy as np
import pytest
from astropy import constants as const
from astropy import cosmology as ac
from astropy import units as u

from curling.cosmology import Cosmology, dls_ds_fast
from curling.kernels import cosmology as kc

RTOL = 1e-10
#: 0 < z1 < z2 < 20 grid
Z_GRID = [0.01, 0.1, 0.4, 1.0, 2.5, 6.0, 12.0, 19.9]
PAIRS = [(a, b) for a, b in itertools.combinations(Z_GRID, 2)]
Z1 = np.array([p[0] for p in PAIRS])
Z2 = np.array([p[1] for p in PAIRS])
FLAT = list(itertools.product([0.05, 0.3, 1.0], [-2.0, -1.0, -0.3]))
#: (omega_m, omega_de, w, wa): open, closed, w0-wa flat and non-flat
NON_FLAT = [
    (0.3, 0.6, -1.0, 0.0),
    (0.3, 0.8, -1.0, 0.0),
    (0.05, 0.7, -2.0, 0.0),
    (1.0, 0.3, -0.3, 0.0),
    (0.3, 0.65, -0.9, 0.4),
    (0.25, 0.85, -1.2, -0.5),
]
W0WA_FLAT = [(0.3, -0.9, 0.4), (0.05, -1.5, -1.0), (1.0, -0.5, 1.0)]


def relerr(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b) / np.abs(b))


def cases():
    for om, w in FLAT:
        yield Cosmology(om, w, h=0.7)
    for om, ode, w, wa in NON_FLAT:
        yield Cosmology(om, w, h=0.68, omega_de=ode, wa=wa)
    for om, w, wa in W0WA_FLAT:
        yield Cosmology(om, w, h=0.72, wa=wa)


CASES = list(cases())
IDS = [repr(c) for c in CASES]


# -- distances against astropy -------------------------------------------------------------------

@pytest.mark.parametrize("cosmo", CASES, ids=IDS)
def test_distances_match_astropy(cosmo):
    ref = cosmo.to_astropy()
    assert ref.Tcmb0.value == 0.0
    np.testing.assert_allclose(cosmo.hubble_distance, ref.hubble_distance.to_value(u.Mpc), rtol=1e-15)
    # z1 = 0 to every grid redshift
    z = np.array(Z_GRID)
    assert relerr(cosmo.comoving_distance(z), ref.comoving_distance(z).to_value(u.Mpc)) < RTOL
    assert relerr(cosmo.comoving_transverse_distance(z),
                  ref.comoving_transverse_distance(z).to_value(u.Mpc)) < RTOL
    assert relerr(cosmo.angular_diameter_distance(z),
                  ref.angular_diameter_distance(z).to_value(u.Mpc)) < RTOL
    # every pair 0 < z1 < z2 < 20
    assert relerr(cosmo.angular_diameter_distance(Z1, Z2),
                  ref.angular_diameter_distance(Z1, Z2).to_value(u.Mpc)) < RTOL
    assert relerr(cosmo.comoving_distance(Z1, Z2),
                  ref._integral_comoving_distance_z1z2(Z1, Z2).to_value(u.Mpc)) < RTOL


@pytest.mark.parametrize("cosmo", [CASES[0], CASES[4], CASES[9], CASES[10], CASES[-1]],
                         ids=lambda c: repr(c))
def test_high_redshift_matches_astropy(cosmo):
    """Up to recombination (z = 1100) to 1e-10 (the brief asks 1e-8)."""
    ref = cosmo.to_astropy()
    z = np.array([50.0, 300.0, 1100.0])
    assert relerr(cosmo.comoving_distance(z), ref.comoving_distance(z).to_value(u.Mpc)) < RTOL
    assert relerr(cosmo.angular_diameter_distance(2.0, z),
                  ref.angular_diameter_distance(2.0, z).to_value(u.Mpc)) < RTOL


def test_phantom_dark_energy_matches_astropy():
    """w < -2 narrows the panels (singularities near the real axis): still 1e-10 at w = -4."""
    cosmo = Cosmology(0.1, -4.0)
    ref = cosmo.to_astropy()
    assert relerr(cosmo.angular_diameter_distance(Z1, Z2),
                  ref.angular_diameter_distance(Z1, Z2).to_value(u.Mpc)) < RTOL


@pytest.mark.parametrize("om, ode, w0, wa", [(0.05, 0.95, -2.0, 0.0), (0.3, 0.8, -1.0, 0.0),
                                             (0.3, 0.65, -0.9, 0.4), (0.1, 0.9, -4.0, 0.0)])
def test_kernel_against_tight_quadpack(om, ode, w0, wa):
    """The kernel alone against QUADPACK at epsrel = 1e-13 (tighter than astropy's defaults): 1e-12."""
    from scipy.integrate import quad

    ok = 1.0 - om - ode

    def inv_e(z):
        f_de = (1 + z) ** (3 * (1 + w0 + wa)) * math.exp(-3 * wa * z / (1 + z))
        return 1.0 / math.sqrt(om * (1 + z) ** 3 + ok * (1 + z) ** 2 + ode * f_de)

    for z1, z2 in [(0.0, 0.3), (0.4, 0.41), (0.4, 6.0), (0.0, 19.9), (3.0, 1100.0)]:
        pts = [z for z in (1.0, 3.0, 10.0, 30.0, 100.0, 300.0) if z1 < z < z2]
        ref = quad(inv_e, z1, z2, epsabs=0.0, epsrel=1e-13, limit=500, points=pts or None)[0]
        assert abs(kc.comoving_los(z1, z2, om, ode, w0, wa) / ref - 1) < 1e-12


def test_curvature_is_continuous_at_flat():
    flat = Cosmology(0.3, -1.0)
    z = np.array([0.5, 3.0, 20.0, 1100.0])
    d0 = flat.angular_diameter_distance(z)
    for eps in (1e-14, 1e-9, 1e-5):
        for sign in (1.0, -1.0):
            d = Cosmology(0.3, -1.0, omega_de=0.7 + sign * eps).angular_diameter_distance(z)
            # d ln D / d omega_k is O(1): the change is of order eps, and continuous
            assert relerr(d, d0) < 10 * eps + 1e-15
    # the Taylor-series branch and sinh/sin branch agree where they meet (|ok| chi^2 = 1e-3)
    for ok in (1e-3, -1e-3):
        chi = 1.0
        below = kc.transverse(chi * (1 - 1e-12), ok) / (1 - 1e-12)
        above = kc.transverse(chi * (1 + 1e-12), ok) / (1 + 1e-12)
        exact = math.sinh(math.sqrt(ok) * chi) / math.sqrt(ok) if ok > 0 else \
            math.sin(math.sqrt(-ok) * chi) / math.sqrt(-ok)
        assert abs(below / exact - 1) < 1e-14 and abs(above / exact - 1) < 1e-14


def test_scalars_arrays_and_broadcasting():
    c = Cosmology()
    assert isinstance(c.comoving_distance(1.0), float)
    assert isinstance(c.angular_diameter_distance(0.4, 2.0), float)
    zs = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    d = c.angular_diameter_distance(0.4, zs)
    assert d.shape == (2, 3)
    np.testing.assert_allclose(d[1, 2], c.angular_diameter_distance(0.4, 6.0), rtol=1e-15)
    d = c.angular_diameter_distance(np.array([[0.1], [0.5]]), np.array([1.0, 2.0, 3.0]))
    assert d.shape == (2, 3)
    assert c.comoving_distance(0.0) == 0.0
    assert c.angular_diameter_distance(2.0, 2.0) == 0.0
    assert c.comoving_distance([0.5, 1.0]).shape == (2,)


# -- lensing ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("cosmo", CASES, ids=IDS)
def test_dls_ds_matches_astropy(cosmo):
    ref = cosmo.to_astropy()
    z_l = 0.4
    zs = np.array([0.41, 0.7, 1.0, 2.0, 3.5, 6.0, 10.0, 19.9])
    expect = (ref.angular_diameter_distance(z_l, zs) / ref.angular_diameter_distance(zs)).value
    got = cosmo.dls_ds(z_l, zs)
    assert relerr(got, expect) < RTOL
    # the fast paths give the same numbers, for sources in any order
    perm = np.array([5, 0, 7, 2, 1, 6, 3, 4])
    assert np.array_equal(cosmo.dls_ds_many(z_l, zs[perm]), got[perm])
    out = np.empty(zs.size)
    assert cosmo.dls_ds_many(z_l, zs, out) is out
    assert isinstance(cosmo.dls_ds(z_l, 2.0), float)
    # one source alone integrates in one piece, not chained through the others: same to rounding
    assert abs(cosmo.dls_ds(z_l, 2.0) / got[3] - 1) < 1e-14


def test_dls_ds_fast_is_flat_wcdm():
    zs = np.array([3.0, 1.0, 6.0])
    out = np.empty(3)
    for om, w in FLAT:
        res = dls_ds_fast(0.4, zs, om, w, out)
        assert res is out
        np.testing.assert_array_equal(out, Cosmology(om, w).dls_ds(0.4, zs))
    # the unchecked paths return 0 for sources at or in front of the lens
    dls_ds_fast(0.4, np.array([0.2, 0.4, 2.0]), 0.3, -1.0, out)
    assert out[0] == 0.0 and out[1] == 0.0 and out[2] > 0.0
    assert Cosmology().dls_ds_many(1.0, np.array([0.5, 1.0]))[:2].tolist() == [0.0, 0.0]
    assert dls_ds_fast(0.4, np.empty(0), 0.3, -1.0, np.empty(0)).size == 0


def test_dls_ds_lenstool_reference():
    """Lenstool's D_ls/D_s for z_l = 0.4, z_s = 10, flat (0.3, -1) (reference README: 0.835646)."""
    assert abs(Cosmology().dls_ds(0.4, 10.0) - 0.835646) < 5e-7


@pytest.mark.parametrize("cosmo", [CASES[4], CASES[9], CASES[10], CASES[-1]], ids=lambda c: repr(c))
def test_sigma_crit_matches_astropy_units(cosmo):
    ref = cosmo.to_astropy()
    z_l, zs = 0.3, np.array([0.8, 2.0, 7.0])
    d_l = ref.angular_diameter_distance(z_l)
    d_s = ref.angular_diameter_distance(zs)
    d_ls = ref.angular_diameter_distance(z_l, zs)
    expect = (const.c ** 2 / (4 * np.pi * const.G) * d_s / (d_l * d_ls)).to_value(u.M_sun / u.kpc ** 2)
    assert relerr(cosmo.sigma_crit(z_l, zs), expect) < RTOL
    assert isinstance(cosmo.sigma_crit(z_l, 2.0), float)
    assert abs(cosmo.sigma_crit(z_l, 2.0) / expect[1] - 1) < RTOL


def test_kpc_per_arcsec_lenstool_reference():
    c = Cosmology(0.3, -1.0, 0.7)
    assert abs(c.kpc_per_arcsec(0.4) / 5.3729344 - 1) < 1e-7
    ref = c.to_astropy()
    z = np.array([0.1, 0.4, 2.0])
    expect = ref.kpc_proper_per_arcmin(z).to_value(u.kpc / u.arcsec)
    assert relerr(c.kpc_per_arcsec(z), expect) < RTOL


# -- validation ------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    (dict(omega_m=0.0), r"omega_m.*0 < omega_m <= 1.*0\.0"),
    (dict(omega_m=-0.1), r"omega_m.*-0\.1"),
    (dict(omega_m=1.5), r"omega_m.*1\.5"),
    (dict(omega_m=float("nan")), r"omega_m.*nan"),
    (dict(omega_m="abc"), r"omega_m.*'abc'"),
    (dict(h=0.0), r"h must.*h > 0.*0\.0"),
    (dict(h=-0.7), r"h must.*-0\.7"),
    (dict(h=float("inf")), r"h must.*inf"),
    (dict(w=float("nan")), r"w must.*nan"),
    (dict(w=None), r"w must be a real number.*None"),
    (dict(wa=float("-inf")), r"wa must.*-inf"),
    (dict(omega_de=float("nan")), r"omega_de must.*nan"),
    (dict(omega_de=2.0), r"omega_de=2\.0.*E\(z\)\^2 <= 0"),
])
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Cosmology(**kwargs)


def test_bad_redshifts_raise():
    c = Cosmology()
    with pytest.raises(ValueError, match=r"z1 must be finite and >= 0.*-0\.5"):
        c.angular_diameter_distance(-0.5)
    with pytest.raises(ValueError, match=r"z2 must be finite and >= 0.*nan"):
        c.angular_diameter_distance(0.1, [1.0, float("nan")])
    with pytest.raises(ValueError, match=r"z2 must be >= z1.*z1=2\.0.*z2=1\.0"):
        c.angular_diameter_distance(2.0, 1.0)
    with pytest.raises(ValueError, match=r"z2 must be >= z1"):
        c.comoving_distance([0.1, 3.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="do not broadcast"):
        c.comoving_distance([0.1, 0.2], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"z_s must be > z_l=0\.4.*\[0\.3, 0\.4\]"):
        c.dls_ds(0.4, [0.3, 0.4, 2.0])
    with pytest.raises(ValueError, match=r"z_s must be > z_l=0\.4.*0\.2"):
        c.dls_ds(0.4, 0.2)
    with pytest.raises(ValueError, match=r"z_l must be one finite redshift >= 0.*-1"):
        c.dls_ds(-1, 2.0)
    with pytest.raises(ValueError, match=r"z_s must be finite and >= 0.*-2\.0"):
        c.dls_ds(0.4, [-2.0])
    with pytest.raises(ValueError, match=r"z_l must be > 0.*0\.0"):
        c.sigma_crit(0.0, 2.0)
    with pytest.raises(ValueError, match=r"z_s must be > z_l"):
        c.sigma_crit(0.5, 0.5)
    with pytest.raises(ValueError, match=r"z must be finite and >= 0.*-1\.0"):
        c.kpc_per_arcsec(-1.0)


# -- the object --------------------------------------------------------------------------------------

def test_defaults_and_flat():
    c = Cosmology()
    assert (c.omega_m, c.w, c.h, c.omega_de, c.wa) == (0.3, -1.0, 0.7, None, 0.0)
    assert c.flat and c.omega_k == 0.0
    assert not Cosmology(omega_de=0.6).flat
    assert Cosmology(omega_m=0.25, omega_de=0.75).flat
    assert abs(Cosmology(omega_de=0.6).omega_k - 0.1) < 1e-15
    np.testing.assert_allclose(c.hubble_distance, 299792.458 / 70.0, rtol=1e-15)
    assert isinstance(Cosmology(np.float32(0.3)).omega_m, float)


def test_clone_and_frozen():
    c = Cosmology()
    d = c.clone(omega_m=0.25, w=-0.8)
    assert (d.omega_m, d.w, d.h) == (0.25, -0.8, 0.7)
    assert c.omega_m == 0.3 and d != c
    assert c.clone() == c and hash(c.clone()) == hash(c)
    assert c.clone(omega_de=0.6).omega_de == 0.6
    with pytest.raises(ValueError, match=r"omega_m.*2"):
        c.clone(omega_m=2)
    with pytest.raises(TypeError, match="omega_mm"):
        c.clone(omega_mm=0.3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.omega_m = 0.4
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.w = -0.5
    assert pickle.loads(pickle.dumps(d)) == d


def test_astropy_round_trip():
    expected = {
        Cosmology(): ac.FlatwCDM,
        Cosmology(wa=0.3): ac.Flatw0waCDM,
        Cosmology(omega_de=0.6): ac.wCDM,
        Cosmology(omega_de=0.6, wa=0.3): ac.w0waCDM,
    }
    for c, cls in expected.items():
        a = c.to_astropy()
        assert type(a) is cls
        assert Cosmology.from_astropy(a) == c
    c = Cosmology.from_astropy(ac.FlatLambdaCDM(H0=67.0, Om0=0.31, Tcmb0=0))
    assert c == Cosmology(0.31, -1.0, 0.67)
    c = Cosmology.from_astropy(ac.LambdaCDM(H0=70.0, Om0=0.3, Ode0=0.65, Tcmb0=0))
    assert c == Cosmology(0.3, -1.0, 0.7, omega_de=0.65)
    with pytest.raises(ValueError, match=r"Tcmb0=2\.7255.*clone\(Tcmb0=0\)"):
        Cosmology.from_astropy(ac.Planck18)
    with pytest.raises(TypeError, match="wpwaCDM"):
        Cosmology.from_astropy(ac.wpwaCDM(H0=70, Om0=0.3, Ode0=0.7))
