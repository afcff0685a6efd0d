"""Slow, obviously correct twins of curling's kernels, written independently of them.

They use other formulas than the kernels (one-dimensional homoeoid integrals, line-of-sight
integrals, plain loops), so agreement is evidence, not a tautology.
"""
import math

import numpy as np
from scipy import integrate

C_KMS = 299792.458
ARCSEC = 180 * 3600 / math.pi


def b0(sigma):
    """6 pi sigma^2/c^2 in arcsec."""
    return 6 * math.pi * (sigma / C_KMS) ** 2 * ARCSEC


def eps_of(e):
    """Kassiola-Kovner eps from Lenstool's ellipticite (textbook form)."""
    return 0.0 if e == 0 else (1 - math.sqrt(1 - e * e)) / e


def kappa_dpie(x, y, x0, y0, e, theta, a, s, b0_):
    """SPEC 2.1 closed-form convergence (D_ls/D_s = 1), scalar."""
    eps = eps_of(e)
    t = math.radians(theta)
    dx, dy = x - x0, y - y0
    xp = math.cos(t) * dx + math.sin(t) * dy
    yp = -math.sin(t) * dx + math.cos(t) * dy
    rho2 = xp ** 2 / (1 + eps) ** 2 + yp ** 2 / (1 - eps) ** 2
    if math.isinf(s):
        return b0_ / 2 / math.sqrt(a * a + rho2)
    return b0_ / 2 * s / (s - a) * (1 / math.sqrt(a * a + rho2) - 1 / math.sqrt(s * s + rho2))


def alpha_dpie_integral(x, y, x0, y0, e, theta, a, s, b0_):
    """Deflection of an elliptical dPIE by the homoeoid integrals (Keeton 2001, eq. 27-28):
    alpha_x' = q x' J0, alpha_y' = q y' J1, J_n = int_0^1 kappa(xi(u)) / (1-(1-q^2)u)^(n+1/2) du,
    xi(u)^2 = u (x'^2 + y'^2/(1-(1-q^2)u)), for kappa constant on x'^2 + y'^2/q^2 = xi^2."""
    eps = eps_of(e)
    q = (1 - eps) / (1 + eps)
    t = math.radians(theta)
    dx, dy = x - x0, y - y0
    xp = math.cos(t) * dx + math.sin(t) * dy
    yp = -math.sin(t) * dx + math.cos(t) * dy

    def kap(xi2):
        rho2 = xi2 / (1 + eps) ** 2
        if math.isinf(s):
            return b0_ / 2 / math.sqrt(a * a + rho2)
        return b0_ / 2 * s / (s - a) * (1 / math.sqrt(a * a + rho2) - 1 / math.sqrt(s * s + rho2))

    def integrand(u, n):
        w = 1 - (1 - q * q) * u
        return kap(u * (xp * xp + yp * yp / w)) / w ** (n + 0.5)

    j0 = integrate.quad(integrand, 0, 1, args=(0,), epsabs=0, epsrel=1e-13, limit=200)[0]
    j1 = integrate.quad(integrand, 0, 1, args=(1,), epsabs=0, epsrel=1e-13, limit=200)[0]
    axp, ayp = q * xp * j0, q * yp * j1
    return (math.cos(t) * axp - math.sin(t) * ayp, math.sin(t) * axp + math.cos(t) * ayp)


def alpha_dpie_circular(x, y, x0, y0, a, s, b0_):
    """SPEC 2.1 circular closed form alpha(R) = b0 s/(s-a) [(sqrt(a^2+R^2)-a) - (sqrt(s^2+R^2)-s)]/R."""
    dx, dy = np.asarray(x) - x0, np.asarray(y) - y0
    r = np.hypot(dx, dy)
    # (sqrt(a^2+R^2) - a)/R written as R/(sqrt(a^2+R^2) + a) to keep digits at small R
    with np.errstate(invalid="ignore", divide="ignore"):
        amp = b0_ * s / (s - a) * (r / (np.sqrt(a * a + r * r) + a) - r / (np.sqrt(s * s + r * r) + s))
        return np.nan_to_num(amp * dx / r), np.nan_to_num(amp * dy / r)


def kappa_nfw_los(R, rs, ks):
    """NFW convergence by the line-of-sight integral of rho = rho_s/((r/rs)(1+r/rs)^2):
    kappa = 2 ks int_0^inf dz' / (X' (1+X')^2), X' = sqrt(R^2 + z^2)/rs, with ks = rho_s rs/Sigma_cr
    (z in units of rs)."""
    X = R / rs

    def f(z):
        r = math.sqrt(X * X + z * z)
        return 1 / (r * (1 + r) ** 2)

    return 2 * ks * integrate.quad(f, 0, np.inf, epsabs=0, epsrel=1e-12, limit=400)[0]


def fd_jacobian(fun, x, y, h=1e-3):
    """Fourth-order central differences of a vector field fun(x, y) -> (fx, fy).

    Returns dfx/dx, dfx/dy, dfy/dx, dfy/dy."""
    def d(axis):
        out = []
        for k, c in ((-2, 1), (-1, -8), (1, 8), (2, -1)):
            xx = x + k * h if axis == 0 else x
            yy = y + k * h if axis == 1 else y
            out.append((c, fun(xx, yy)))
        fx = sum(c * v[0] for c, v in out) / (12 * h)
        fy = sum(c * v[1] for c, v in out) / (12 * h)
        return fx, fy

    fxx, fyx = d(0)
    fxy, fyy = d(1)
    return fxx, fxy, fyx, fyy


def brute_images(model, z_s, bx, by, domain, h, patches=(), patch_h=None):
    """Images of a point source by brute-force ray shooting, independent of curling's finder.

    The domain is covered by a uniform grid of spacing ``h``; each square is cut into two
    triangles, mapped to the source plane through ``model.ray_trace``, and every triangle that
    contains the source yields an image (its barycentric point). ``patches`` are boxes
    ``(x0, x1, y0, y1)``, aligned to the coarse grid, that are re-gridded at ``patch_h`` (member
    cores). Hits closer than 3 grid steps are one image. Returns a list of (x, y) arrays, one per
    source, with the grid step of each image.
    """
    def grid(x0, x1, y0, y1, step):
        nx = int(round((x1 - x0) / step))
        ny = int(round((y1 - y0) / step))
        gx = np.linspace(x0, x1, nx + 1)
        gy = np.linspace(y0, y1, ny + 1)
        X, Y = np.meshgrid(gx, gy)
        BX, BY = model.ray_trace(X, Y, z_s)
        return X, Y, BX, BY

    pieces = []
    X, Y, BX, BY = grid(*domain, h)
    excl = np.zeros((X.shape[0] - 1, X.shape[1] - 1), bool)
    for (x0, x1, y0, y1) in patches:
        cxm = 0.5 * (X[:-1, :-1] + X[1:, 1:])
        cym = 0.5 * (Y[:-1, :-1] + Y[1:, 1:])
        excl |= (cxm > x0) & (cxm < x1) & (cym > y0) & (cym < y1)
    pieces.append((X, Y, BX, BY, excl, h))
    for (x0, x1, y0, y1) in patches:
        P = grid(x0, x1, y0, y1, patch_h)
        pieces.append((*P, np.zeros((P[0].shape[0] - 1, P[0].shape[1] - 1), bool), patch_h))
    out = []
    for sx, sy in zip(np.atleast_1d(bx), np.atleast_1d(by)):
        hits = []
        for X, Y, BX, BY, excl, step in pieces:
            rx, ry = BX - sx, BY - sy
            corners = [(slice(None, -1), slice(None, -1)), (slice(None, -1), slice(1, None)),
                       (slice(1, None), slice(1, None)), (slice(1, None), slice(None, -1))]
            for tri in ((0, 1, 2), (0, 2, 3)):
                vx = [rx[corners[k]] for k in tri]
                vy = [ry[corners[k]] for k in tri]
                # the origin is inside when the three edge cross products share a sign
                c = [vx[k] * vy[(k + 1) % 3] - vy[k] * vx[(k + 1) % 3] for k in range(3)]
                inside = (((c[0] >= 0) & (c[1] >= 0) & (c[2] >= 0)) |
                          ((c[0] <= 0) & (c[1] <= 0) & (c[2] <= 0))) & ~excl
                for j, i in zip(*np.nonzero(inside)):
                    xs = [X[corners[k]][j, i] for k in tri]
                    ys = [Y[corners[k]][j, i] for k in tri]
                    w = np.array([c[1][j, i], c[2][j, i], c[0][j, i]])
                    w = w / w.sum()
                    hits.append((float(np.dot(w, xs)), float(np.dot(w, ys)), step))
        merged = []
        for x, y, step in hits:
            if all(math.hypot(x - mx, y - my) > 3 * max(step, ms) for mx, my, ms in merged):
                merged.append((x, y, step))
        out.append(np.array(merged).reshape(-1, 3))
    return out
