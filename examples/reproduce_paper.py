"""Reproduce the paper's experiments blind (Xie, Shan, Li et al. 2024, CURLING I, Sect. 4).

Every fit starts from the priors alone: the staged search of :mod:`curling.search` (the path
``curling fit`` takes; the pixelated fit's search climbs the source plane, then the image
plane, then the pixels), then emcee at the paper's setting (100 walkers x 10^4 steps, 3000
burn-in). The input values (``truth.json``) are read only to compare: pulls, the magnification
bias against the input model and the mass profile against the input profile.

    python examples/reproduce_paper.py                       # point fits of the four clusters
    python examples/reproduce_paper.py --pixelated-steps 300  # + a short pixelated chain (A2744)
    python examples/reproduce_paper.py --quick --out /tmp/q   # a small run of one cluster (~1 min)

OUT (default ./paper-run) holds one run directory per cluster (observations, model file,
``fits/<likelihood>-emcee/{results.h5,checkpoint.h5,fit.json}``), ``summary.json`` (every
number below, for programs), ``summary.md`` (the same as tables next to the paper's numbers) and
the figures (stacked cosmology, mass profiles, relative magnification error maps). Both summary
files are rewritten atomically after every fit, and an interrupted run resumes: a finished fit
(its ``results.h5``) is read back, an unfinished one continues from its emcee checkpoint (the
search is seeded, so the walkers' start is the same and the checkpoint is accepted).
"""
import argparse
import json
import os
import time
import warnings

import numpy as np

import curling
from curling import analysis, figures, paper
from curling._files import atomic_write
from curling.critical import critical_curves
from curling.grid import Grid
from curling.results import Results
from curling.runs import RunDir, build_model, fit

POINT = ("image_plane", "source_plane")   # the paper's point fits: the image plane (Eq. 12)
PIXELATED = "pixelated"
Z_S = 10.0                                 # source redshift of the magnification analysis
RADII = (5.0, 10.0, 20.0, 40.0, 60.0)      # arcsec, the mass-profile table
PROFILE_RADII = np.unique(np.r_[RADII, np.arange(2.0, 61.0, 2.0)])   # arcsec, its figure
QUICK = {"nwalkers": 20, "nsteps": 60, "burn": 20}
#: the moves of the point fits, with the paper's walkers, steps and burn-in: differential
#: evolution with snooker moves in 1 / r_cut (curling.samplers.emcee, docs/sampling.md); the
#: paper's own runs used emcee's stretch move
POINT_MOVES = {"moves": "de", "reparam": "auto"}
QUICK_SEARCH = {"ndraw": 300, "maxiter": 20, "popsize": 5, "local_maxiter": 300,
                "target_maxiter": 100}


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawTextHelpFormatter)
    names = list(curling.clusters.available())
    ap.add_argument("--quick", action="store_true",
                    help=f"small chains {QUICK} and a small search, one cluster, few draws")
    ap.add_argument("--clusters", nargs="+", default=None, choices=names,
                    help="clusters to fit (default: all four; quick: a2744)")
    ap.add_argument("--likelihoods", nargs="+", default=list(POINT), choices=list(POINT),
                    help="point likelihoods fitted on every cluster (default: both planes)")
    ap.add_argument("--pixelated-steps", type=int, default=0, metavar="N",
                    help="steps of the pixelated chain on --pixelated-cluster (0: none; the "
                         "paper: 10000)")
    ap.add_argument("--pixelated-walkers", type=int, default=100, metavar="N")
    ap.add_argument("--pixelated-cluster", default="a2744", choices=names)
    ap.add_argument("--pixelated-search-maxiter", type=int, default=None, metavar="N",
                    help="Nelder-Mead iterations of the search's last stage on the pixelated "
                         "likelihood, from the image-plane optimum (~1.5 calls each; default "
                         "2000, quick: 100)")
    ap.add_argument("--out", default="paper-run", help="output directory")
    ap.add_argument("--seed", type=int, default=0, help="seed of the mock clusters and the fits")
    ap.add_argument("--draws", type=int, default=None,
                    help="posterior draws of the mass profiles (default 2000, the paper's; "
                         "quick: 50)")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="write the figures (default yes)")
    args = ap.parse_args(argv)
    if args.pixelated_steps < 0:
        ap.error(f"--pixelated-steps must be >= 0, got {args.pixelated_steps}")
    if args.pixelated_walkers < 18:
        ap.error(f"--pixelated-walkers must be >= 18 (2 x the 9 free parameters), got "
                 f"{args.pixelated_walkers}")
    if args.clusters is None:
        args.clusters = [args.pixelated_cluster] if args.quick else names
    if args.pixelated_search_maxiter is None:
        args.pixelated_search_maxiter = 100 if args.quick else 2000
    if args.pixelated_search_maxiter < 1:
        ap.error(f"--pixelated-search-maxiter must be >= 1, got {args.pixelated_search_maxiter}")
    if args.draws is None:
        args.draws = 50 if args.quick else 2000
    return args


def _write_json(path, obj):
    with atomic_write(path) as tmp, open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1, default=_jsonable)


def _write_text(path, text):
    with atomic_write(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)


def _jsonable(v):
    if isinstance(v, (np.integer, np.floating, np.bool_)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON-able: {v!r}")


def run_dir(out, name, seed):
    """The run directory of a mock cluster (simulated once; kept when it exists)."""
    path = os.path.join(out, name)
    if not os.path.isfile(os.path.join(path, "model.json")):
        curling.clusters.load(name, seed=seed).save(path, figure=False, all_sources=False)
    return RunDir(path)


def run_fit(run, likelihood, options, seed, search_options):
    """A blind fit (staged search from the priors, then emcee) or its finished results."""
    d = run.fit_dir(likelihood, "emcee")
    res_path, meta_path = os.path.join(d, "results.h5"), os.path.join(d, "fit.json")
    if os.path.isfile(res_path) and os.path.isfile(meta_path):
        with open(meta_path) as fh:
            meta = json.load(fh)
        same = all(meta["options"].get(k) == v for k, v in options.items())
        if same and meta.get("start") == "search":
            return Results.load(res_path), meta, True
    res, d = fit(run, likelihood, "emcee", dict(options), start="search", seed=seed,
                 progress=False, search_options=search_options)
    with open(meta_path) as fh:
        meta = json.load(fh)
    return res, meta, False


def input_params(cluster):
    """The input values of the parameters (``MockCluster.truth["params"]`` without placing the
    sources again): for the comparisons only."""
    p = dict(cluster.mass.params)
    p["cosmology.omega_m"] = cluster.mass.cosmology.omega_m
    p["cosmology.w"] = cluster.mass.cosmology.w
    return p


def fit_numbers(run, cluster, likelihood, res, meta, grid, mu_fid, draws):
    """Everything compared with the input model: pulls, magnification bias, mass profile."""
    model, _ = build_model(run, likelihood)
    truth = input_params(cluster)
    q = res.quantiles([0.16, 0.5, 0.84])
    params = {}
    for j, p in enumerate(res.param_names):
        lo, med, hi = (float(v) for v in q[:, j])
        sig = 0.5 * (hi - lo)
        t = truth.get(p)
        params[p] = {"median": med, "p16": lo, "p84": hi, "best": float(res.best_theta[j]),
                     "input": t,
                     "pull": None if t is None or sig <= 0 else (med - t) / sig}
    mu_best = analysis.magnification_map(model, res.best_theta, grid, Z_S)
    mu_med = analysis.magnification_map(model, res.median_theta, grid, Z_S)
    prof = analysis.mass_profile(model, res, PROFILE_RADII, n_draws=draws, seed=0,
                                 truth=cluster.mass)
    st = res.settings
    ncall = st.get("ncall") or 0
    tau = res.autocorr_time
    return {
        "likelihood": likelihood,
        "setting": {k: st.get(k) for k in ("nwalkers", "nsteps", "burn")},
        "moves": st.get("moves"),
        "reparam": st.get("reparam"),
        "wall_s": meta["seconds"],
        "search_s": (meta.get("search") or {}).get("seconds"),
        "search_ncall": (meta.get("search") or {}).get("ncall"),
        "sampler_s": st.get("elapsed_s"),
        "ncall": ncall,
        "per_call_ms": 1e3 * st["elapsed_s"] / ncall if ncall else None,
        "tau_max": None if tau is None else float(np.max(tau)),
        "tau": None if tau is None else tau.tolist(),
        "n_tau": res.diagnostics.get("n_tau"),
        "converged": res.converged,
        "verdict": res.verdict,
        "acceptance": float(np.mean(res.acceptance_fraction)),
        "chi2_best": meta.get("chi2_best"),
        "params": params,
        "bias_best": {f"{k:g}": float(v) for k, v in
                      analysis.magnification_bias(mu_best, mu_fid).items()},
        "bias_median": {f"{k:g}": float(v) for k, v in
                        analysis.magnification_bias(mu_med, mu_fid).items()},
        "mass_profile": {"radii_arcsec": PROFILE_RADII.tolist(), "n_draws": int(prof["n_draws"]),
                         **{k: np.asarray(prof[k]).tolist()
                            for k in ("median", "p16", "p84", "truth", "best")}},
    }, prof, mu_best


def stacked(pdfs):
    """The product of the per-cluster (Omega_m, w) posteriors (paper Fig. 8)."""
    st = analysis.stack_pdfs(pdfs) if len(pdfs) > 1 else next(iter(pdfs.values()))
    s = analysis.pdf_summary(st)
    return st, {p.split(".")[1]: {k: float(s[p][k]) for k in ("median", "p16", "p84", "mean",
                                                                "std")}
                for p in ("cosmology.omega_m", "cosmology.w")}


def pixelated_call_ms(run, theta, reuse=True, n=10):
    """Wall time of one pixelated log-probability call at ``theta`` (ms, median of ``n``),
    measured once after the fit and kept in its directory (``call_ms.json``)."""
    path = os.path.join(run.fit_dir(PIXELATED, "emcee"), "call_ms.json")
    if reuse and os.path.isfile(path):
        with open(path) as fh:
            return json.load(fh)["ms"]
    model, _ = build_model(run, PIXELATED)
    model.log_prob(theta)                  # compile / warm
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        model.log_prob(theta)
        ts.append(time.perf_counter() - t0)
    ms = 1e3 * float(np.median(ts))
    _write_json(path, {"ms": ms, "n": n, "load_average": list(os.getloadavg())})
    return ms


def main(argv=None):
    args = parse(argv)
    os.makedirs(args.out, exist_ok=True)
    warnings.simplefilter("ignore")        # unconverged chains are reported in the summary
    point_opts = {**(QUICK if args.quick else paper.EMCEE_SETTING), **POINT_MOVES}
    search_opts = dict(QUICK_SEARCH) if args.quick else None
    grid = Grid(72.0, 0.18)
    summary = {"reference": paper.REFERENCE, "paper": paper.as_dict(), "quick": args.quick,
               "seed": args.seed, "point_setting": point_opts, "clusters": {},
               "load_average": list(os.getloadavg()),
               "numba_threads": os.environ.get("NUMBA_NUM_THREADS")}
    pdfs = {lk: {} for lk in args.likelihoods}
    t_all = time.perf_counter()

    def save():
        summary["stacked"] = {}
        for lk, d in pdfs.items():
            if d:
                st, num = stacked(d)
                summary["stacked"][lk] = {"clusters": list(d), **num}
                if args.figures and len(d) == len(args.clusters):
                    figures.plot_cosmology(d, st, os.path.join(args.out,
                                                               f"cosmology_stack_{lk}.png"))
        summary["seconds"] = time.perf_counter() - t_all
        summary["load_average_now"] = list(os.getloadavg())
        _write_json(os.path.join(args.out, "summary.json"), summary)
        _write_text(os.path.join(args.out, "summary.md"), markdown(summary))

    jobs = [(name, lk, point_opts, search_opts) for name in args.clusters
            for lk in args.likelihoods]
    if args.pixelated_steps:
        pix = {"nwalkers": args.pixelated_walkers, "nsteps": args.pixelated_steps,
               "burn": int(round(0.3 * args.pixelated_steps))}
        # the pixelated search keeps the default point stages even with --quick (they cost
        # seconds; its climb on the pixels starts from their image-plane optimum)
        jobs.append((args.pixelated_cluster, PIXELATED, pix,
                     {"target_maxiter": args.pixelated_search_maxiter}))
    cache = {}
    kept = {}                              # the pixelated cluster's fits: the joint figures
    for name, lk, opts, sopts in jobs:
        run = run_dir(args.out, name, args.seed)
        if name not in cache:
            cluster = run.cluster()        # carries the input values: comparisons only
            mu_fid = analysis.magnification_map(cluster.mass, None, grid, Z_S)
            cache[name] = (cluster, mu_fid)
        cluster, mu_fid = cache[name]
        t0 = time.perf_counter()
        res, meta, done = run_fit(run, lk, opts, args.seed, sopts)
        num, prof, mu_best = fit_numbers(run, cluster, lk, res, meta, grid, mu_fid, args.draws)
        if lk == PIXELATED:
            num["per_call_ms_measured"] = pixelated_call_ms(run, res.best_theta, done)
            full = paper.EMCEE_SETTING
            num["projected_paper_setting_h"] = (full["nwalkers"] * full["nsteps"]
                                                * num["per_call_ms"] / 3.6e6)
        else:
            pdfs[lk][name] = analysis.cosmology_pdf(res)
        summary["clusters"].setdefault(name, {})[lk] = num
        print(f"{name} {lk}: {'read back' if done else 'fitted'} in "
              f"{time.perf_counter() - t0:.0f} s (fit {num['wall_s']:.0f} s), "
              f"{'converged' if num['converged'] else 'unconverged'}, tau_max "
              f"{num['tau_max']:.0f} steps, Omega_m {_q(num['params']['cosmology.omega_m'])}, "
              f"w {_q(num['params']['cosmology.w'])}", flush=True)
        if args.figures:
            tag = f"{name}_{lk}"
            figures.plot_mass_profile(prof, os.path.join(args.out, f"{tag}_mass_profile.png"))
            if name == args.pixelated_cluster:
                curves = critical_curves(cluster.mass, Z_S, grid=Grid(80.0, 0.25))
                figures.plot_relative_error(analysis.relative_error_map(mu_best, mu_fid), grid,
                                            curves, os.path.join(args.out, f"{tag}_relerr.png"))
                kept[lk] = (res, analysis.conditional_median(mu_best, mu_fid))
        save()
    if kept:
        comparison_figures(args, kept, input_params(cache[args.pixelated_cluster][0]))
    print(markdown(summary))
    return summary


def comparison_figures(args, kept, truth):
    """The pixelated cluster's fits on common axes: the conditional median of the recovered
    magnification (paper Fig. 7) and, with a pixelated fit, the point and pixelated posteriors
    overlaid (paper Fig. 3)."""
    import logging
    name = args.pixelated_cluster
    kinds = sorted({"pixelated" if lk == PIXELATED else "point" for lk in kept})
    figures.plot_conditional_median({lk: c for lk, (_, c) in kept.items()},
                                    os.path.join(args.out, f"{name}_conditional_median.png"),
                                    paper=kinds)
    if PIXELATED in kept and POINT[0] in kept:
        logging.disable(logging.WARNING)   # the corner package logs every empty contour level
        try:
            figures.corner_compare(kept[POINT[0]][0], kept[PIXELATED][0],
                                   labels=(POINT[0], PIXELATED), truths=truth,
                                   path=os.path.join(args.out, f"{name}_corner.png"))
        finally:
            logging.disable(logging.NOTSET)


def _q(d, n=3):
    return f"{d['median']:.{n}f} (+{d['p84'] - d['median']:.{n}f} -{d['median'] - d['p16']:.{n}f})"


def _pull(d):
    return "-" if d.get("pull") is None else f"{d['pull']:+.2f}"


def markdown(s):
    """The summary as Markdown tables, the paper's numbers next to ours."""
    pc = paper.COSMOLOGY
    mb = paper.MAGNIFICATION_BIAS
    out = ["# CURLING I reproduced blind", "",
           f"Seed {s['seed']}; point setting {s['point_setting']}"
           f"{' (quick: indicative only)' if s['quick'] else ''}; every chain started from the "
           f"staged search from the priors; {s['seconds']:.0f} s in all; load average at the "
           f"start {s['load_average'][0]:.2f}.", "",
           "## Per cluster", "",
           "| cluster | likelihood | walkers x steps (burn) | wall (s) | per call (ms) | tau_max "
           "(steps) | n_tau | converged | Omega_m | pull | w | pull |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, fits in s["clusters"].items():
        for lk, v in fits.items():
            st = v["setting"]
            om, w = v["params"]["cosmology.omega_m"], v["params"]["cosmology.w"]
            out.append(f"| {name} | {lk} | {st['nwalkers']} x {st['nsteps']} ({st['burn']}) | "
                       f"{v['wall_s']:.0f} | {v['per_call_ms']:.3g} | {v['tau_max']:.0f} | "
                       f"{v['n_tau']:.1f} | {'yes' if v['converged'] else 'no'} | {_q(om)} | "
                       f"{_pull(om)} | {_q(w)} | {_pull(w)} |")
    out += ["", "## Stacked (Omega_m, w) (product of the per-cluster posteriors)", "",
            "| | Omega_m | w |", "| --- | --- | --- |",
            f"| paper, point, stacked | {pc['stacked point']['omega_m'][0]} +- "
            f"{pc['stacked point']['omega_m'][1]} | {pc['stacked point']['w'][0]} +- "
            f"{pc['stacked point']['w'][1]} |"]
    for lk, v in s.get("stacked", {}).items():
        out.append(f"| ours, {lk}, {len(v['clusters'])} clusters | {_q(v['omega_m'])} | "
                   f"{_q(v['w'])} |")
    out += ["", "## Magnification bias at z_s = 10 (minimum chi2 / posterior medians)", "",
            "| cluster | likelihood | mu = 10 | mu = 1000 |", "| --- | --- | --- | --- |",
            f"| paper (A2744-like) | point | {mb['point'][10.0]} | {mb['point'][1000.0]} |",
            f"| paper (A2744-like) | pixelated | {mb['pixelated'][10.0]} | "
            f"{mb['pixelated'][1000.0]} |"]
    for name, fits in s["clusters"].items():
        for lk, v in fits.items():
            b, m = v["bias_best"], v["bias_median"]
            out.append(f"| {name} | {lk} | {b['10']:.3g} / {m['10']:.3g} | "
                       f"{b['1000']:.3g} / {m['1000']:.3g} |")
    out += ["", "## Enclosed mass M(<R), posterior median / input (16-84 % band in brackets)", "",
            "| cluster | likelihood | " + " | ".join(f'R = {r:g}"' for r in RADII) + " |",
            "| --- | --- | " + " | ".join("---" for _ in RADII) + " |"]
    for name, fits in s["clusters"].items():
        for lk, v in fits.items():
            p = v["mass_profile"]
            cells = [f"{m / t:.3f} ({lo / t:.3f}-{hi / t:.3f})"
                     for r, m, lo, hi, t in zip(p["radii_arcsec"], p["median"], p["p16"],
                                                p["p84"], p["truth"]) if r in RADII]
            out.append(f"| {name} | {lk} | " + " | ".join(cells) + " |")
    pix = [(n, v[PIXELATED]) for n, v in s["clusters"].items() if PIXELATED in v]
    for name, v in pix:
        out += ["", f"Pixelated ({name}): {v['ncall']} calls in {v['sampler_s']:.0f} s of "
                    f"sampling, {v['per_call_ms']:.3g} ms a call in the chain "
                    f"({v['per_call_ms_measured']:.3g} ms a single call); the paper's setting "
                    f"(10^6 calls) would take {v['projected_paper_setting_h']:.1f} h."]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
