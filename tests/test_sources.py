"""The Sérsic profile (SPEC 5) against independent truth: scipy quadrature of the written-out
profile, numpy's exp/log, and the closed forms of the incomplete gamma function."""
import math

import numpy as np
import pytest
from astropy import units as u
from scipy import integrate, special

from curling.kernels import sersic as ks
from curling.sources import Sersic, SersicPack, flux_from_mag, sersic_b

INDICES = [0.5, 1.0, 2.5, 4.0, 4.5, 8.0]


def profile(src, x, y, ie):
    """Independent NumPy twin of the profile: I_e exp(-b [(R/R_e)^(1/n) - 1])."""
    ph = math.radians(src.phi)
    dx, dy = np.asarray(x) - src.x, np.asarray(y) - src.y
    xp = math.cos(ph) * dx + math.sin(ph) * dy
    yp = -math.sin(ph) * dx + math.cos(ph) * dy
    r = np.sqrt(xp ** 2 + (yp / src.q) ** 2)
    b = special.gammaincinv(2 * src.n, 0.5)
    return ie * np.exp(-b * ((r / src.r_eff) ** (1 / src.n) - 1))


def flux_inside(src, ie, radius):
    """2 pi q int_0^radius I(R) R dR by adaptive quadrature in ln R (an elliptical annulus of
    semi-major axis R has area 2 pi q R dR)."""
    b = special.gammaincinv(2 * src.n, 0.5)

    def f(t):
        r = math.exp(t)
        return 2 * math.pi * src.q * ie * math.exp(-b * ((r / src.r_eff) ** (1 / src.n) - 1)) * r * r

    lo = math.log(src.r_eff) - 40.0
    hi = math.log(radius)
    mid = math.log(src.r_eff)
    if hi <= mid:
        return integrate.quad(f, lo, hi, limit=400, epsabs=0, epsrel=1e-12)[0]
    return (integrate.quad(f, lo, mid, limit=400, epsabs=0, epsrel=1e-12)[0]
            + integrate.quad(f, mid, hi, limit=400, epsabs=0, epsrel=1e-12)[0])


@pytest.mark.parametrize("n", INDICES)
def test_half_light_and_total_flux_by_quadrature(n):
    src = Sersic(0.3, -0.2, 25.0, 0.45, n, 0.62, 37.0, 2.0)
    ie = src.I_e()
    total = flux_inside(src, ie, src.r_eff * 1e6 ** max(n, 1))
    half = flux_inside(src, ie, src.r_eff)
    f_mag = 10 ** (-0.4 * (25.0 - 28.0))
    assert total == pytest.approx(f_mag, rel=1e-9)          # closed form F(I_e) and the zero point
    assert half == pytest.approx(0.5 * f_mag, rel=1e-9)     # b_n = gammaincinv(2n, 1/2)
    assert src.total_flux() == pytest.approx(f_mag, rel=1e-14)
    # the closed form of the SPEC, written out
    b = sersic_b(n)
    closed = 2 * math.pi * n * src.q * src.r_eff ** 2 * ie * math.exp(b) * math.gamma(2 * n) / b ** (2 * n)
    assert closed == pytest.approx(f_mag, rel=1e-12)
    assert src.flux_fraction_within(src.r_eff) == pytest.approx(0.5, rel=1e-12)


def test_known_b_values_and_zero_point():
    # Ciotti & Bertin (1999) asymptotic b_n = 2n - 1/3 + 4/(405 n) + 46/(25515 n^2) is good to
    # ~1e-6 at n = 4
    assert sersic_b(4.0) == pytest.approx(8 - 1 / 3 + 4 / 1620 + 46 / (25515 * 16), rel=1e-6)
    assert sersic_b(1.0) == pytest.approx(1.678346990, rel=1e-9)
    assert flux_from_mag(28.0) == pytest.approx(1.0)
    assert flux_from_mag(23.0, zero_point=25.5) == pytest.approx(10.0)
    src = Sersic(0, 0, 26.0, 0.3, 1.0, 1.0, 0.0, 3.0)
    assert src.total_flux(zero_point=26.0) == pytest.approx(1.0)


@pytest.mark.parametrize("n", INDICES)
def test_kernel_intensity_matches_numpy_twin(n):
    rng = np.random.default_rng(7)
    src = Sersic(0.7, -1.1, 24.3, 0.55, n, 0.41, -63.0, 1.5)
    x = np.concatenate([[src.x], rng.uniform(-6, 6, 5000), src.x + 10 ** rng.uniform(-9, 0, 500)])
    y = np.concatenate([[src.y], rng.uniform(-6, 6, 5000), src.y + 10 ** rng.uniform(-9, 0, 500)])
    got = src.intensity(x, y)
    ref = profile(src, x, y, src.I_e())
    big = ref > 1e-290  # below, the kernel's exp is clamped at e^-708 (documented)
    # exp(-x) carries the rounding of its argument x = b (R/R_e)^(1/n) ~ up to 700: relative
    # error ~ x * 1e-16 in any implementation; allow 4e-15 per unit of x
    x_arg = -np.log(ref[big] / (src.I_e() * math.exp(src.b_n)))
    assert np.all(np.abs(got[big] / ref[big] - 1) < 2e-14 + 4e-15 * x_arg)
    assert np.all(got[~big] < 1e-290)
    assert got[0] == pytest.approx(src.I_e() * math.exp(src.b_n), rel=1e-14)  # the centre


def test_elliptical_geometry():
    src = Sersic(1.0, 2.0, 25.0, 0.5, 1.5, 0.4, 30.0, 2.0)
    ie = src.I_e()
    b = src.b_n
    ph = math.radians(30.0)
    for r in (0.1, 0.5, 1.3):
        expect = ie * math.exp(-b * ((r / 0.5) ** (1 / 1.5) - 1))
        # along the major axis at distance r and along the minor axis at distance q r
        xa, ya = 1.0 + r * math.cos(ph), 2.0 + r * math.sin(ph)
        xb, yb = 1.0 - 0.4 * r * math.sin(ph), 2.0 + 0.4 * r * math.cos(ph)
        assert src.intensity(xa, ya) == pytest.approx(expect, rel=1e-13)
        assert src.intensity(xb, yb) == pytest.approx(expect, rel=1e-13)
    assert float(src.intensity(1.0 + 0.5 * math.cos(ph), 2.0 + 0.5 * math.sin(ph))) == \
        pytest.approx(ie, rel=1e-13)


def test_kernel_log_exp_against_numpy():
    rng = np.random.default_rng(3)
    x = np.concatenate([10 ** rng.uniform(-300, 300, 20000), rng.uniform(0, 700, 20000)])
    lg = np.empty_like(x)
    ex = np.empty_like(x)
    ks.log_exp_check(x, lg, ex)
    assert np.max(np.abs(lg - np.log(x)) / np.maximum(1.0, np.abs(np.log(x)))) < 4e-16
    m = x < 700
    assert np.max(np.abs(ex[m] / np.exp(-x[m]) - 1)) < 1e-15


def test_several_sources_sum():
    rng = np.random.default_rng(5)
    srcs = [Sersic(*rng.uniform(-1, 1, 2), rng.uniform(24, 26), rng.uniform(0.3, 0.8),
                   n, rng.uniform(0.3, 1), rng.uniform(0, 180), z)
            for n, z in ((4.5, 1.5), (2.5, 2.4), (1.0, 3.8))]
    pack = SersicPack.from_sources(srcs, truncation=0.0)
    x, y = rng.uniform(-3, 3, (2, 3000))
    ref = sum(profile(s, x, y, s.I_e()) for s in srcs)
    assert np.max(np.abs(pack.intensity(x, y) / ref - 1)) < 2e-13
    assert len(pack) == 3 and pack.z.tolist() == [1.5, 2.4, 3.8]
    assert np.allclose(pack.total_flux(), [s.total_flux() for s in srcs])


@pytest.mark.parametrize("n", [1.0, 4.5])
def test_truncation_radius_and_lost_flux(n):
    src = Sersic(0, 0, 25.0, 0.4, n, 0.7, 0.0, 2.0)  # major axis along +x
    ie = src.I_e()
    for t in (1e-8, 1e-4):
        rt = src.truncation_radius(t)
        assert float(profile(src, rt, 0.0, ie) / ie) == pytest.approx(t, rel=1e-10)
        lost = 1 - flux_inside(src, ie, rt) / src.total_flux()
        assert src.truncated_flux_fraction(t) == pytest.approx(lost, rel=1e-6, abs=1e-15)
        # the kernel drops the light beyond R_t and keeps it inside
        pack = SersicPack.from_sources([src], truncation=t)
        assert pack.intensity(rt * 1.0001, 0.0) == 0.0
        assert pack.intensity(rt * 0.9999, 0.0) > 0.0
    assert src.truncation_radius(0.0) == math.inf and src.truncated_flux_fraction(0.0) == 0.0


@pytest.mark.parametrize("n,core", [(4.5, 0.04), (1.0, 0.1), (2.5, 0.5)])
def test_core_conserves_flux_and_is_continuous(n, core):
    src = Sersic(0.2, 0.1, 25.0, 0.4, n, 0.6, 50.0, 2.0)
    ph = math.radians(50.0)

    def capped(r):  # along the major axis, from the kernel
        return float(src.intensity(0.2 + r * math.cos(ph), 0.1 + r * math.sin(ph), core=core))

    inside = integrate.quad(lambda r: 2 * math.pi * src.q * capped(r) * r, 0, core,
                            epsabs=0, epsrel=1e-12)[0]
    exact_inside = src.core_flux_fraction(core) * src.total_flux()
    assert inside == pytest.approx(exact_inside, rel=1e-10)
    assert capped(core * (1 + 1e-9)) == pytest.approx(capped(core * (1 - 1e-9)), rel=1e-6)
    assert capped(core * 1.5) == pytest.approx(float(src.intensity(
        0.2 + 1.5 * core * math.cos(ph), 0.1 + 1.5 * core * math.sin(ph))), rel=1e-14)
    assert capped(0.0) < src.I_e() * math.exp(src.b_n)  # the cusp is gone


def test_quantities_and_replace():
    src = Sersic(1 * u.arcsec, 60 * u.mas, 25.0, 0.5 * u.arcsec, 1.0, 0.5, 0.5 * u.rad, 2.0)
    assert src.y == pytest.approx(0.06) and src.phi == pytest.approx(math.degrees(0.5))
    s2 = src.replace(n=2.0)
    assert s2.n == 2.0 and s2.b_n == pytest.approx(sersic_b(2.0)) and src.n == 1.0
    with pytest.raises(ValueError, match="unknown parameter"):
        src.replace(sigma=3)


@pytest.mark.parametrize("kw,match", [
    (dict(q=0.0), "axis ratio q"), (dict(q=1.2), "axis ratio q"), (dict(q=-0.3), "axis ratio q"),
    (dict(n=0.0), "Sérsic index n"), (dict(n=-1.0), "Sérsic index n"),
    (dict(r_eff=0.0), "r_eff"), (dict(r_eff=-0.3), "r_eff"), (dict(x=math.nan), "x must be finite"),
    (dict(mag=math.inf), "mag must be finite"), (dict(z=0.0), "redshift z"),
])
def test_bad_parameters(kw, match):
    p = dict(x=0.0, y=0.0, mag=25.0, r_eff=0.5, n=1.0, q=0.5, phi=0.0, z=2.0)
    p.update(kw)
    with pytest.raises(ValueError, match=match):
        Sersic(**p)


def test_bad_types_and_options():
    with pytest.raises(TypeError, match="r_eff must be a real number"):
        Sersic(0, 0, 25, "big", 1, 0.5, 0, 2)
    with pytest.raises(ValueError, match="in arcsec-compatible units"):
        Sersic(0, 0, 25, 0.5 * u.kpc, 1, 0.5, 0, 2)
    src = Sersic(0, 0, 25, 0.5, 1, 0.5, 0, 2)
    with pytest.raises(ValueError, match="truncation"):
        SersicPack.from_sources([src], truncation=1.0)
    with pytest.raises(ValueError, match="core"):
        SersicPack.from_sources([src], core=-0.1)
    with pytest.raises(TypeError, match="Sersic"):
        SersicPack.from_sources([src, "galaxy"])
    with pytest.raises(ValueError, match="same shape"):
        src.intensity(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="Sérsic index"):
        sersic_b(0.0)
