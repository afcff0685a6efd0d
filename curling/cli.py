"""The ``curling`` command.

Subcommands are data: :data:`SUBCOMMANDS` maps a name to a :class:`Subcommand` (a help line, a
function adding its arguments to an ``argparse`` parser, and a function running it from the
parsed namespace and returning the exit status). To add one::

    SUBCOMMANDS["simulate"] = Subcommand("simulate observations", _simulate_arguments,
                                         _simulate_run)

Exit status: 0 on success, 2 for invalid arguments (unknown cluster, bad sizes or redshifts,
an output path that is not a usable directory), 1 when writing fails.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ._cli_base import CliError, _positive_float, _positive_int, _seed
from ._cli_data import _maps_arguments, _maps_run, _simulate_arguments, _simulate_run

__all__ = ["main", "build_parser", "Subcommand", "SUBCOMMANDS", "CliError"]


@dataclass(frozen=True)
class Subcommand:
    """One subcommand of ``curling``.

    Attributes
    ----------
    help : str
        One line shown by ``curling --help``.
    description : str
        Paragraph shown by ``curling <name> --help``.
    add_arguments : callable(argparse.ArgumentParser) -> None
    run : callable(argparse.Namespace) -> int
        Returns the exit status; raises :class:`CliError` for reported errors.
    """

    help: str
    description: str
    add_arguments: Callable
    run: Callable


# ------------------------------------------------------------------------------------------
# curling fit
# ------------------------------------------------------------------------------------------
def _fit_arguments(p):
    from . import plugins

    likelihoods = plugins.available_likelihoods()
    samplers = plugins.available_samplers()
    p.add_argument("run", metavar="DIR", type=Path,
                   help="run directory written by 'curling simulate' (holds model.json, the "
                        "starting model and priors, and the observations; truth.json is not "
                        "needed); the fit goes to DIR/fits/LIKELIHOOD-SAMPLER/. Or a "
                        "Lenstool .par file: its model, priors, catalogue and forme; results.h5, "
                        "bayes.dat and best.par go to <stem>_fit/ next to it")
    p.add_argument("--likelihood", action="append", choices=likelihoods, metavar="NAME",
                   help=f"likelihood plugin, one of {', '.join(likelihoods)}; give it twice for "
                        "a joint fit (the log-likelihoods add). Default: image_plane")
    p.add_argument("--free-sources", action="store_true",
                   help="free the modelled sources of the likelihoods that have them (the "
                        "pixelated one): every Sersic shape parameter sampled, fluxes solved "
                        "linearly at each call. Default: sources fixed at their input values")
    p.add_argument("--sampler", choices=samplers, default="emcee",
                   help=f"sampler plugin, one of {', '.join(samplers)} (default: emcee)")
    p.add_argument("--setting", choices=("short", "paper"), default=None,
                   help="the sampler's setting (its SHORT or PAPER options). short: emcee 24 "
                        "walkers with differential-evolution moves until converged (at most "
                        "200000 steps), dynesty 60 live points; paper: 100 walkers x 10000 "
                        "steps (3000 burn-in), dynesty 500 live points (default: short; for a "
                        ".par file with 'runmode inverse 3 rate nsample' the setting that line "
                        "maps to, see docs/lenstool.md)")
    p.add_argument("--nwalkers", type=_positive_int, default=None, help="emcee walkers")
    p.add_argument("--nsteps", type=_positive_int, default=None, help="emcee steps per walker")
    p.add_argument("--burn", type=int, default=None, help="emcee steps discarded at the start")
    p.add_argument("--nlive", type=_positive_int, default=None, help="dynesty live points")
    p.add_argument("--dlogz", type=_positive_float, default=None,
                   help="dynesty stopping criterion on the remaining evidence")
    p.add_argument("--start", choices=("search", "map", "prior", "truth"), default="search",
                   help="emcee walkers: 'search' (default) runs the staged blind search from the "
                        "priors (prior draws and differential evolution on the source-plane "
                        "likelihood, Nelder-Mead on the fit's own; a pixelated fit climbs the image-plane "
                        "likelihood in between) and starts the walkers around "
                        "its mode with the spread of the local curvature; 'map' around a "
                        "multi-start MAP fit (source plane, refined through the same chain of "
                        "likelihoods); 'prior' drawn from the prior; 'truth' a small ball "
                        "around the input values of truth.json (for tests and comparisons only: "
                        "it knows the answer)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="sampler seed (default 0)")
    p.add_argument("--processes", type=_positive_int, default=1, metavar="N",
                   help="worker processes (multiprocessing; default 1). For several nodes use "
                        "MPI, see docs/mpi.md")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (search) or bars (sampler)")


def _setting(sampler, setting):
    """The options of a sampler plugin's ``SHORT`` or ``PAPER`` setting (a new dict)."""
    from . import plugins

    opts = getattr(plugins.sampler_class(sampler), setting.upper(), None)
    if not opts:
        raise CliError(f"the sampler {sampler!r} declares no {setting} setting "
                       f"({setting.upper()} class attribute)")
    return dict(opts)


def _print_best(out):
    """The best sample's ln L and positive chi2, as recorded in the fit's ``fit.json``."""
    import json
    try:
        with open(os.path.join(out, "fit.json")) as fh:
            meta = json.load(fh)
    except (OSError, ValueError):
        return
    if meta.get("lnL_best") is None:
        return
    chi2 = meta.get("chi2_best")
    print(f"  best sample: lnL = {meta['lnL_best']:.6g}"
          + ("" if chi2 is None else f", chi2 = {chi2:.6g}"))


def _fit_par(args, opts, t0):
    """``curling fit model.par``: the model a Lenstool file describes (curling.io.par_fit)."""
    from .io.par_fit import fit_par

    if args.likelihood:
        raise CliError("--likelihood does not apply to a .par file: its 'forme' selects the "
                       "likelihood")
    if getattr(args, "free_sources", False):
        raise CliError("--free-sources does not apply to a .par file (its sources are point "
                       "images)")
    print(f"curling fit: {args.run}, sampler {args.sampler} {opts}")
    try:
        res, out = fit_par(args.run, args.sampler, opts, seed=args.seed,
                           processes=args.processes, progress=not args.quiet)
    except (ValueError, NotImplementedError) as exc:
        raise CliError(str(exc)) from None
    print(res.summary())
    b = res.best_index
    print(f"  best sample: lnL = {res.log_likelihood[b]:.6g}, chi2 = {res.chi2[b]:.6g}")
    print(f"  {res.verdict}")
    print(f"  results: {out}/results.h5, {out}/bayes.dat, {out}/best.par, {out}/chires.dat")
    print(f"  done in {time.perf_counter() - t0:.1f} s")
    return 0


def _par_setting(args):
    """The sampler options a ``.par`` file's ``runmode inverse`` line maps to (else short)."""
    from . import plugins
    from .io.par_inverse import sampler_options
    from .io.par_model import parse_par, read_par

    try:
        opts = sampler_options(parse_par(args.run), plugins.sampler_class(args.sampler),
                               read_par(args.run).ndim)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return dict(opts) if opts is not None else _setting(args.sampler, "short")


def _fit_run(args):
    from .runs import RunDir, fit

    t0 = time.perf_counter()
    if str(args.run).endswith(".par") and args.run.is_file():
        opts = _par_setting(args) if args.setting is None else _setting(args.sampler, args.setting)
        opts.update({k: getattr(args, k) for k in ("nwalkers", "nsteps", "burn", "nlive", "dlogz")
                     if getattr(args, k) is not None and k in opts})
        if opts.get("burn") is not None and "nsteps" in opts and \
                not 0 <= opts["burn"] < opts["nsteps"]:
            raise CliError(f"--burn must be in [0, nsteps); got burn={opts['burn']}, "
                           f"nsteps={opts['nsteps']} (the file's runmode inverse and the "
                           "options given)")
        return _fit_par(args, opts, t0)
    try:
        run = RunDir(args.run)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    lk = args.likelihood or ["image_plane"]
    if len(set(lk)) != len(lk):
        raise CliError(f"--likelihood given twice with the same name: {lk}")
    lk = lk[0] if len(lk) == 1 else lk
    opts = _setting(args.sampler, args.setting or "short")
    given = {k: getattr(args, k) for k in ("nwalkers", "nsteps", "burn", "nlive", "dlogz")
             if getattr(args, k) is not None}
    wrong = [k for k in given if k not in opts]
    if wrong:
        raise CliError(f"option(s) {['--' + k for k in wrong]} do not apply to the "
                       f"{args.sampler} sampler")
    opts.update(given)
    if opts.get("burn") is not None and "nsteps" in opts and \
            not 0 <= opts["burn"] < opts["nsteps"]:
        raise CliError(f"--burn must be in [0, nsteps); got burn={opts['burn']}, "
                       f"nsteps={opts['nsteps']}")
    lk_opts = {"free_sources": True} if getattr(args, "free_sources", False) else None
    print(f"curling fit: {run.path}, likelihood {lk}{' (free sources)' if lk_opts else ''}, "
          f"sampler {args.sampler} {opts}")
    try:
        res, out = fit(run, lk, args.sampler, opts, start=args.start, seed=args.seed,
                       processes=args.processes, progress=not args.quiet,
                       likelihood_options=lk_opts)
    except (ValueError, NotImplementedError) as exc:
        raise CliError(str(exc)) from None
    print(res.summary())
    _print_best(out)
    print(f"  {res.verdict}")
    print(f"  results: {out}/results.h5")
    print(f"  done in {time.perf_counter() - t0:.1f} s")
    return 0


# ------------------------------------------------------------------------------------------
# curling chires
# ------------------------------------------------------------------------------------------
def _chires_arguments(p):
    p.add_argument("par", metavar="FILE", type=Path,
                   help="a Lenstool .par file (a best.par, or any file: its potentiel values, "
                        "z_m_limit starting redshifts and prior centres are evaluated)")
    p.add_argument("--out", type=Path, default=None, metavar="PATH",
                   help="the chires.dat-like table (default: <stem>_chires.dat next to FILE)")


def _chires_run(args):
    """``curling chires model.par``: per-image residuals (curling.analysis.chires)."""
    from .analysis.chires import residuals, write_chires
    from .io.par_fit import _par_start
    from .io.par_model import parse_par, read_par

    if not args.par.is_file():
        raise CliError(f"no such file: {args.par}")
    try:
        model = read_par(args.par)
        theta = _par_start(model, parse_par(args.par)) if model.ndim else None
        tab = residuals(model, theta)
    except (ValueError, TypeError) as exc:
        raise CliError(str(exc)) from None
    out = args.out if args.out is not None else args.par.with_name(f"{args.par.stem}_chires.dat")
    write_chires(out, tab)
    cols = ["family", "id", "x_obs", "y_obs", "x_pred", "y_pred", "offset", "chi2", "found"]
    tab[cols].pprint(max_lines=-1, max_width=-1)
    m = tab.meta
    print(f"chi2 = {m['chi2']:.6g} over {len(tab) - m['n_lost']} paired images, "
          f"{m['n_lost']} without a counterpart; rms = {m['rms_image']:.4g}\"; "
          f"lnL (paired) = {m['log_likelihood_paired']:.6g}, lnL (sampling policy) = "
          f"{m['log_likelihood']:.6g}")
    print(f"  written: {out}")
    return 0


# ------------------------------------------------------------------------------------------
# curling report
# ------------------------------------------------------------------------------------------
def _report_arguments(p):
    p.add_argument("run", metavar="DIR", type=Path,
                   help="run directory with fits (DIR/fits/*/results.h5); the report goes to "
                        "DIR/report/")
    p.add_argument("--draws", type=_positive_int, default=200, metavar="N",
                   help="posterior draws of the mass-profile bands (default 200; the paper: 2000)")
    p.add_argument("--zs", type=_positive_float, default=10.0, metavar="Z",
                   help="source redshift of the magnification analysis (default 10)")


def _terminal_summary(path):
    """The aligned text summary written next to ``summary.md`` (the Markdown if it is missing)."""
    text = os.path.splitext(os.fspath(path))[0] + ".txt"
    with open(text if os.path.exists(text) else path) as fh:
        return fh.read()


def _report_run(args):

    from .report import report
    from .runs import RunDir

    try:
        run = RunDir(args.run)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            path = report(run, n_draws=args.draws, z_s=args.zs)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    print(_terminal_summary(path))
    return 0


# ------------------------------------------------------------------------------------------
# curling demo
# ------------------------------------------------------------------------------------------
def _demo_arguments(p):
    p.add_argument("--out", type=Path, default=Path("curling-demo"), metavar="DIR",
                   help="run directory (default ./curling-demo)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the simulation and the chains (default 0); the same seed gives "
                        "the same numbers")
    p.add_argument("--setting", choices=("short", "paper"), default="short",
                   help="short (default, minutes on a laptop: a blind search, then the "
                        "source-plane fit until converged and the pixelated chain stopped at "
                        "200 steps, flagged unconverged) "
                        "or the paper's setting (hours to days)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


#: the step limit of the short demo's pixelated chain (~50 ms a call); its point fit (the
#: source plane) runs the short setting until converged
DEMO_STEPS = 200
#: the demo's point-image likelihood: the source plane converges in minutes (docs/sampling.md,
#: "Convergence"); the image plane needs ~10^6 calls of ~0.3 ms for 50 tau
DEMO_POINT = "source_plane"
#: the demo search's Nelder-Mead budget on the fit's own likelihood (iterations, ~1.5 calls
#: each): the pixelated climb from the image-plane optimum reaches the mode of the A2744-like
#: mock in ~2500 calls (docs/sampling.md, "The pixelated likelihood")
DEMO_TARGET_ITER = 1500


def _demo_run(args):

    from .clusters import load
    from .report import report
    from .runs import fit, write_model_par

    t0 = time.perf_counter()
    stages = []
    print(f"curling demo: the A2744-like mock cluster, seed {args.seed}, {args.setting} setting, "
          f"in {args.out}")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create {str(args.out)!r}: {exc}", 1) from None
    c = load("a2744", seed=args.seed)
    c.save(args.out, figure=True, all_sources=False)
    write_model_par(args.out)
    stages.append(("simulate", time.perf_counter() - t0))
    opts = _setting("emcee", args.setting)
    settings = {DEMO_POINT: dict(opts), "pixelated": dict(opts)}
    if args.setting == "short":
        # the pixelated chain: a step limit of minutes; its verdict says unconverged
        settings["pixelated"]["nsteps"] = DEMO_STEPS
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lk in (DEMO_POINT, "pixelated"):
            t1 = time.perf_counter()
            print(f"  fitting with the {lk} likelihood ({settings[lk]})")
            res, _ = fit(args.out, lk, "emcee", dict(settings[lk]), start="search", seed=args.seed,
                         progress=not args.quiet,
                         search_options={"target_maxiter": DEMO_TARGET_ITER})
            print(f"  {lk}: {res.verdict}")
            stages.append((f"fit {lk}", time.perf_counter() - t1))
        t1 = time.perf_counter()
        path = report(args.out)
        stages.append(("report", time.perf_counter() - t1))
    print(_terminal_summary(path))
    for name, dt in stages:
        print(f"  {name:20s} {dt:8.1f} s")
    print(f"  total {time.perf_counter() - t0:.1f} s; everything is in {args.out}")
    return 0


# ------------------------------------------------------------------------------------------
# curling bench
# ------------------------------------------------------------------------------------------
def _bench_arguments(p):
    p.add_argument("--repeat", type=_positive_int, default=20, metavar="N",
                   help="timed repetitions per operation (median reported; default 20)")


def _bench_run(args):
    from .bench import run
    run(repeat=args.repeat)
    return 0


# ------------------------------------------------------------------------------------------
# the registry and the entry point
# ------------------------------------------------------------------------------------------
#: name -> Subcommand
SUBCOMMANDS = {
    "maps": Subcommand(
        help="convergence and magnification maps (FITS + PNG) of a mock cluster",
        description="Compute the convergence kappa and the magnification mu (signed and |mu|) of "
                    "one of the paper's mock clusters on a square field about its reference "
                    "point, and write them as FITS maps with a sky WCS (North up, East left, "
                    "TAN projection about the cluster's RA/Dec), PNG figures with the critical "
                    "curves overlaid (log scale), and a summary with the effective Einstein "
                    "radius. Files: CLUSTER_zsZ_{kappa,mu,absmu}.fits and "
                    "CLUSTER_zsZ_{kappa,absmu}.png in DIR.",
        add_arguments=_maps_arguments, run=_maps_run),
    "simulate": Subcommand(
        help="simulate the observations of a mock cluster (catalogues, images, truth)",
        description="Build one of the paper's mock clusters from a seed and write its observed "
                    "point-image catalogue (ECSV and Lenstool format), the 400 x 400 JWST-like "
                    "image at 0.18\" of the three modelling sources with its noise map and the "
                    "noise-free truth (pixels.fits, with a sky WCS), the member and source "
                    "catalogues, the starting model and priors of a fit (model.json and its "
                    "Lenstool reading model.par), the true parameters (truth.json, read by "
                    "reports only) and a figure of the field.",
        add_arguments=_simulate_arguments, run=_simulate_run),
    "fit": Subcommand(
        help="fit a simulated cluster with a likelihood and a sampler",
        description="Fit the paper's model (Cluster Halo 1's seven parameters and Omega_m, w free, "
                    "the paper's priors; everything else fixed at its input value) to the "
                    "observations in a run directory, with the image-plane, source-plane or "
                    "pixelated likelihood or any installed likelihood plugin (or several: a joint "
                    "fit) and emcee, dynesty or any installed sampler plugin. Writes "
                    "DIR/fits/LIKELIHOOD-SAMPLER/results.h5 (and a checkpoint: an interrupted fit "
                    "resumes) and prints the posterior summary.",
        add_arguments=_fit_arguments, run=_fit_run),
    "chires": Subcommand(
        help="per-image residuals of a Lenstool .par model (Lenstool's chires)",
        description="Evaluate the model of a Lenstool .par file (a best.par) and print, per "
                    "observed image, the observed and predicted positions, the offset, the chi2 "
                    "term and a flag for an image without a counterpart; the chi2 is finite over "
                    "the paired images (a lost image counts 0, as in Lenstool's chires.dat). "
                    "Writes the table in Lenstool's chires.dat layout.",
        add_arguments=_chires_arguments, run=_chires_run),
    "report": Subcommand(
        help="figures and headline numbers of the fits in a run directory",
        description="For every fit in DIR/fits: the posterior against the input values with "
                    "convergence flags, the image-plane rms and residuals, the magnification "
                    "maps at z_s = 10 against the input model (relative error, area against "
                    "delta mu, conditional median, the bias at mu = 10 and 1000), the mass "
                    "profile with 68/95% bands, the (Omega_m, w) posterior, and point against "
                    "pixelated posteriors. Writes DIR/report/summary.md (with the paper's "
                    "numbers beside ours) and the figures.",
        add_arguments=_report_arguments, run=_report_run),
    "demo": Subcommand(
        help="the main job: simulate the A2744-like cluster, fit it two ways, report",
        description="Simulate the A2744-like mock cluster, fit it with the source-plane and the "
                    "pixelated likelihoods (emcee, started blind: the staged search from the "
                    "priors, never the input model; the short setting runs the source-plane "
                    "chain until converged and stops the pixelated one at 200 steps, reported "
                    "unconverged), and write the report. Deterministic "
                    "for a seed.",
        add_arguments=_demo_arguments, run=_demo_run),
    "bench": Subcommand(
        help="time the headline operations on this machine against their targets",
        description="Median timings of the lensing core (dPIE and cluster deflections on 400 x "
                    "400 points, distance ratios), the image finder and the point likelihoods on "
                    "the A2744-like mock cluster, with their targets. The full suite "
                    "with baseline rows: python -m pytest benchmarks --benchmark-only.",
        add_arguments=_bench_arguments, run=_bench_run),
}


def build_parser(subcommands=None):
    """The ``argparse`` parser of ``curling`` with one sub-parser per subcommand.

    Parameters
    ----------
    subcommands : mapping of str to Subcommand, optional
        Default :data:`SUBCOMMANDS`.
    """
    from ._version import __version__

    subcommands = SUBCOMMANDS if subcommands is None else subcommands
    parser = argparse.ArgumentParser(
        prog="curling",
        description="curling: strong-lens modelling of galaxy clusters (Lenstool conventions). "
                    "Run 'curling COMMAND --help' for the options of a command.")
    parser.add_argument("--version", action="version", version=f"curling {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, cmd in subcommands.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.description)
        cmd.add_arguments(p)
        p.set_defaults(_run=cmd.run, _name=name)
    return parser


def main(argv=None):
    """Run ``curling`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    ``--help`` and argument errors of ``argparse`` return their status (0, 2) instead of
    raising SystemExit, so that ``main([...])`` can be called from Python.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    if getattr(args, "_run", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except CliError as exc:
        print(f"curling {args._name}: error: {exc}", file=sys.stderr)
        return exc.status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
