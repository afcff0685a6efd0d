"""The data subcommands of ``curling``: ``maps`` (convergence and magnification maps,
critical curves) and ``simulate`` (a mock cluster's observations); registered in
:data:`curling.cli.SUBCOMMANDS`."""
from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

from ._cli_base import CliError, _positive_float, _print_files, _seed


# ------------------------------------------------------------------------------------------
# curling maps
# ------------------------------------------------------------------------------------------
def _maps_arguments(p):
    from .clusters import available

    p.add_argument("cluster", metavar="CLUSTER", type=str.lower,
                   help=f"mock cluster, one of: {', '.join(available(follow_up=True))} "
                        f"(case-insensitive)")
    p.add_argument("--zs", type=_positive_float, default=10.0, metavar="Z",
                   help="source redshift of the maps and critical curves, > the cluster redshift "
                        "(default: 10, the paper's magnification maps)")
    p.add_argument("--size", type=_positive_float, default=72.0, metavar="ARCSEC",
                   help="side of the square field centred on the cluster reference point, in "
                        "arcsec (default: 72, the modelling field); the number of pixels is "
                        "round(size / pixel-scale)")
    p.add_argument("--pixel-scale", type=_positive_float, default=0.18, metavar="ARCSEC",
                   help="pixel side in arcsec (default: 0.18, giving 400 x 400 pixels at the "
                        "default size)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed (integer >= 0) of the drawn cluster-member catalogue (default: 0); "
                        "the same seed gives the same members")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory, created if missing; existing files of the same names "
                        "are replaced (default: ./curling-maps-CLUSTER)")
    p.add_argument("--no-members", action="store_true",
                   help="leave out the scaling-relation cluster members (only the Table 1 halos)")


#: bytes of memory per grid pixel that ``curling maps`` holds at once (about 16 float64 maps:
#: coordinates, deflections, Hessian, convergence, magnification and their temporaries)
MAPS_BYTES_PER_PIXEL = 16 * 8


def _available_memory():
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes(n):
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def _maps_run(args):
    import numpy as np

    from ._version import __version__
    from .clusters import available, mass_model, spec
    from .critical import DEFAULT_GRID, critical_curves, einstein_radius, is_closed
    from .grid import Grid
    from .io.fits import write_fits_map
    from .map_plots import save_map_png
    from .maps import convergence, magnification

    t0 = time.perf_counter()
    name = args.cluster
    if name not in available(follow_up=True):
        raise CliError(f"unknown cluster {args.cluster!r}; available clusters: "
                       f"{', '.join(available(follow_up=True))}")
    s = spec(name)
    if not args.zs > s.z_lens:
        raise CliError(f"--zs must be larger than the redshift of {s.label}, z = {s.z_lens}; "
                       f"got {args.zs}")
    try:
        grid = Grid(size=args.size, pixel_scale=args.pixel_scale)
    except ValueError as exc:
        raise CliError(f"invalid --size/--pixel-scale: {exc}") from None
    if grid.nx < 2:
        raise CliError(f"--size {args.size} at --pixel-scale {args.pixel_scale} gives "
                       f"{grid.nx} pixel(s); at least 2 x 2 are needed")
    need = grid.nx * grid.ny * MAPS_BYTES_PER_PIXEL
    avail = _available_memory()
    if avail is not None and need > avail:
        raise CliError(f"--size {args.size} at --pixel-scale {args.pixel_scale} gives a "
                       f"{grid.nx} x {grid.ny} grid, which needs about {_bytes(need)} of memory; "
                       f"{_bytes(avail)} are available. Use a larger --pixel-scale or a smaller "
                       f"--size")
    out = args.out if args.out is not None else Path(f"curling-maps-{name}")
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {str(out)!r} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create the output directory --out {str(out)!r}: "
                       f"{exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise CliError(f"the output directory --out {str(out)!r} is not writable")

    model = mass_model(name, seed=args.seed, with_members=not args.no_members)
    zs = args.zs
    dls_ds = model.dls_ds(zs)
    kappa = convergence(model, grid, zs)
    mu = magnification(model, grid, zs)
    absmu = np.abs(mu)
    curves = critical_curves(model, zs, grid)
    er_grid = grid if (grid.width >= DEFAULT_GRID.width and grid.height >= DEFAULT_GRID.height
                       and grid.pixel_scale <= DEFAULT_GRID.pixel_scale) else DEFAULT_GRID
    er_curves = curves if er_grid is grid else critical_curves(model, zs, er_grid)
    with warnings.catch_warnings():  # open curves are reported in the summary
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            theta_e = einstein_radius(model, zs, curves=er_curves)
        except ValueError:
            theta_e = None
    n_cut = sum(not is_closed(c) for c in er_curves.tangential)

    stem = f"{name}_zs{zs:g}"
    cards = {"CLUSTER": (s.label, "mock cluster (Table 1)"),
             "SEED": (args.seed, "seed of the member catalogue"),
             "MEMBERS": (not args.no_members, "scaling-relation members included")}
    common = dict(z_lens=s.z_lens, z_s=zs, dls_ds=dls_ds, cards=cards, overwrite=True)
    written = []
    try:
        for q, data in (("kappa", kappa), ("mu", mu), ("absmu", absmu)):
            written.append(write_fits_map(out / f"{stem}_{q}.fits", data, grid, s.ra, s.dec,
                                          quantity=q, **common))
        title = f"{s.label}, z_s = {zs:g}" + (" (no members)" if args.no_members else "")
        written.append(save_map_png(out / f"{stem}_kappa.png", kappa, grid, curves=curves,
                                    log=True, vmin=0.05, vmax=max(float(np.nanmax(kappa)), 0.1),
                                    title=title, label=r"convergence $\kappa$"))
        written.append(save_map_png(out / f"{stem}_absmu.png", absmu, grid, curves=curves,
                                    log=True, vmin=1.0, vmax=1e3, title=title,
                                    label=r"magnification $|\mu|$"))
    except OSError as exc:
        raise CliError(f"writing to {str(out)!r} failed: {exc}", status=1) from None

    dt = time.perf_counter() - t0
    members = ("no members" if args.no_members
               else f"{len(model['members'])} members (seed {args.seed})")
    print(f"curling {__version__} maps: {s.label} (z = {s.z_lens}), {members}")
    print(f"  grid {grid.nx} x {grid.ny} pixels of {grid.pixel_scale:g}\" "
          f"({grid.width:g}\" x {grid.height:g}\"), z_s = {zs:g}, D_ls/D_s = {dls_ds:.6f}")
    print(f"  critical curves: {len(curves.tangential)} tangential, {len(curves.radial)} radial")
    where = f"tangential curves on {er_grid.width:g}\" x {er_grid.height:g}\" at " \
            f"{er_grid.pixel_scale:g}\""
    if theta_e is None:
        print(f"  Einstein radius: none (no closed tangential critical curve; {where})")
    else:
        extra = f"; {n_cut} curve(s) cut by the grid border ignored" if n_cut else ""
        print(f"  Einstein radius: {theta_e:.3f} arcsec ({where}{extra})")
    _print_files(written, dt)
    return 0


# ------------------------------------------------------------------------------------------
# curling simulate
# ------------------------------------------------------------------------------------------
def _simulate_arguments(p):
    from .clusters import available

    p.add_argument("cluster", metavar="CLUSTER", type=str.lower,
                   help=f"mock cluster, one of: {', '.join(available(follow_up=True))}")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed (integer >= 0) of the members, the sources and the noise "
                        "(default: 0); the same seed gives the same files")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory, created if missing (default: ./curling-sim-CLUSTER)")
    p.add_argument("--ellipticity", choices=("one_minus_q", "lenstool"), default="one_minus_q",
                   help="reading of Table 1's ellipticities: 1 - b/a (the caption, default) or "
                        "Lenstool's ellipticite")
    p.add_argument("--modelling-only", action="store_true",
                   help="list only the three modelling sources in sources.ecsv (skips placing "
                        "the other Ns - 3 sources, which takes a few seconds each)")
    p.add_argument("--full", action="store_true",
                   help="also write the full simulation of all sources at 0.05\" over 180\" x "
                        "180\" (3600 x 3600 pixels, about a minute) as full.fits")
    p.add_argument("--no-figure", action="store_true", help="do not draw field.png")


def _simulate_run(args):
    from .clusters import available, load, spec
    from .grid import Grid
    from .io.fits import write_fits_map
    from .runs import write_model_par

    t0 = time.perf_counter()
    if args.cluster not in available(follow_up=True):
        raise CliError(f"unknown cluster {args.cluster!r}; available clusters: "
                       f"{', '.join(available(follow_up=True))}")
    out = args.out if args.out is not None else Path(f"curling-sim-{args.cluster}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create the output directory {str(out)!r}: {exc}", 1) from None
    c = load(args.cluster, seed=args.seed, ellipticity=args.ellipticity)
    s = spec(args.cluster)
    print(f"curling simulate: {s.label} (z = {s.z_lens}), seed {args.seed}")
    files = c.save(out, figure=not args.no_figure, all_sources=not args.modelling_only)
    files += write_model_par(out)
    if args.full:
        t1 = time.perf_counter()
        full = c.simulate_full()
        path = out / "full.fits"
        write_fits_map(path, {"DATA": full.data, "NOISE": full.noise},
                       Grid(full.data.shape[1] * full.pixel_scale, full.pixel_scale), s.ra, s.dec,
                       bunit={"DATA": "electron/s", "NOISE": "electron/s"}, z_lens=s.z_lens,
                       overwrite=True)
        files.append(str(path))
        print(f"  full simulation {full.data.shape[1]} x {full.data.shape[0]} in "
              f"{time.perf_counter() - t1:.1f} s")
    for f in c.images:
        print(f"  family {f.name}: z = {f.z:g}, {len(f)} observed images")
    _print_files(files, time.perf_counter() - t0)
    return 0
