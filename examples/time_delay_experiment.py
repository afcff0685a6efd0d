"""H0 from the time delays of a lensed supernova: the follow-up experiment of CURLING II
(Xie, Shan, Shu, Li et al. 2025, arXiv:2510.07131) on the MACS0138-like mock.

    python examples/time_delay_experiment.py --quick     # a few minutes (very short chains)
    python examples/time_delay_experiment.py             # the runs of docs/time_delays.md
    python examples/time_delay_experiment.py --free-omega-m --skip-pixelated   # Omega_m free too

Halo1's 7 parameters and H0 free (Omega_m and w fixed: the paper's main case), every fit started
blind (the staged search of ``curling.search`` from the priors, as ``curling fit --start
search``: prior draws, differential evolution and Nelder-Mead on the source-plane likelihood,
Nelder-Mead on the fit's own, walkers drawn from the local curvature; no truth is read):

1. ``time_delay + image_plane`` through the command line, exactly as

       curling simulate macs0138 --out OUT/macs0138
       curling fit OUT/macs0138 --likelihood image_plane --likelihood time_delay \\
           --start search --nwalkers W --nsteps S

   (``curling fit``'s short setting: run until converged, 50 tau with tau stable to 3 %, at
   most S steps, the first 30 % discarded);
2. ``time_delay + pixelated`` through :func:`curling.runs.fit` (the same fit as ``curling fit
   --likelihood pixelated --likelihood time_delay --start search``: the time-delay term
   marginalises over the supernova's position, ``source="marginal"``, docs/time_delays.md),
   with a budget on the search's Nelder-Mead iterations on the pixelated likelihood
   (``--pixel-search-iter``: it costs ~50-100 ms a call), a step limit (``--pixel-steps``; it
   stops earlier if converged) and optionally a wall-time budget (``--pixel-max-seconds``);
3. with ``--free-omega-m``: the point fit with Omega_m free as well (uniform in 0.05-1, the
   paper's prior; w fixed), the paper's second case, through the Python API.

Writes OUT/macs0138 (the run directory and its fits; an interrupted fit resumes from its
checkpoint), OUT/h0.json (the H0 posteriors, convergence verdicts and wall times next to the
paper's numbers), OUT/h0.png and OUT/corner.png (the point and pixelated posteriors overlaid).
"""
import argparse
import json
import os
import time

import numpy as np

from curling import cli
from curling._files import atomic_write
from curling.results import Results
from curling.runs import RunDir, build_model, fit
from curling.samplers.emcee import EmceeSampler
from curling.search import search

#: CURLING II, H0 in km/s/Mpc (median, +upper, -lower)
PAPER = {"pixelated": (70.39, 0.82, 0.60), "lenstool point model": (69.91, 6.27, 5.50)}
POINT = ["image_plane", "time_delay"]
PIXEL = ["pixelated", "time_delay"]
POINT_NAME, PIXEL_NAME, OM_NAME = ("time_delay + image_plane", "time_delay + pixelated",
                                   "time_delay + image_plane, Omega_m free")
#: steps between the convergence checks of the fit with Omega_m free (each check estimates tau
#: on the whole chain: at tau ~ 700 steps, checks every 100 steps would double the run)
CHECK_EVERY_OMEGA_M = 500
SETTINGS = {
    "quick": {"point": dict(nwalkers=16, nsteps=60), "pixel": dict(nwalkers=16, nsteps=4),
              "pixel_search_iter": 10},
    "full": {"point": dict(nwalkers=32, nsteps=60000), "pixel": dict(nwalkers=16, nsteps=1500),
             "pixel_search_iter": 1500},
}


def h0_summary(res):
    """(median, +upper, -lower) of H0 (16/50/84 % quantiles)."""
    lo, med, hi = res.quantiles([0.16, 0.5, 0.84])[:, res.param_names.index("cosmology.h0")]
    return float(med), float(hi - med), float(med - lo)


def finished(directory, s):
    """The Results of a finished fit in ``directory`` with the walkers and step limit of ``s``
    and its wall time (``fit.json``), or None (then the fit runs, or resumes from its
    checkpoint)."""
    path = os.path.join(directory, "results.h5")
    if not os.path.isfile(path):
        return None
    res = Results.load(path)
    if (res.settings.get("nwalkers"), res.settings.get("nsteps")) != (s["nwalkers"], s["nsteps"]):
        return None
    with open(os.path.join(directory, "fit.json")) as fh:
        seconds = json.load(fh).get("seconds")
    print(f"{directory}: finished, read back ({s['nwalkers']} walkers, at most {s['nsteps']} "
          f"steps)")
    return res, seconds


def point_fit(run, s, seed, quiet):
    """time_delay + image_plane through ``curling fit`` (blind start: the staged search)."""
    done = finished(run.fit_dir(POINT, "emcee"), s)
    if done:
        return done
    argv = ["fit", run.path, "--start", "search", "--seed", str(seed),
            "--nwalkers", str(s["nwalkers"]), "--nsteps", str(s["nsteps"])]
    argv += ["--quiet"] if quiet else []
    for lk in POINT:
        argv += ["--likelihood", lk]
    print("curling " + " ".join(argv[:1] + ["OUT/macs0138"] + argv[2:]))
    if cli.main(argv) != 0:
        raise SystemExit("curling fit failed")
    return finished(run.fit_dir(POINT, "emcee"), s)


def pixel_fit(run, s, seed, search_iter, quiet, max_seconds=None):
    """time_delay + pixelated through :func:`curling.runs.fit` (blind start: the staged search,
    its Nelder-Mead on the pixelated likelihood limited to ``search_iter`` iterations per run;
    the time-delay term marginalises over the supernova's position, the default of ``curling
    fit`` without a point-image term). ``max_seconds`` stops the chain (a checkpoint: run again
    to resume)."""
    done = finished(run.fit_dir(PIXEL, "emcee"), s)
    if done:
        return done
    opts = {"nwalkers": s["nwalkers"], "nsteps": s["nsteps"], "burn": None, "converge": True}
    if max_seconds:
        opts["max_seconds"] = float(max_seconds)
    fit(run, PIXEL, "emcee", opts, start="search", seed=seed, progress=not quiet,
        search_options={"target_maxiter": search_iter})
    return finished(run.fit_dir(PIXEL, "emcee"), s)


def free_omega_m_fit(run, s, seed, quiet):
    """time_delay + image_plane with Omega_m free too (the paper's prior, 0.05-1; w fixed):
    the staged search and emcee until converged, as ``curling fit`` but with these priors (and
    a convergence check every :data:`CHECK_EVERY_OMEGA_M` steps)."""
    mf = run.model_file()
    base = mf.priors()
    from curling.likelihoods.time_delay import TimeDelay
    free = {**TimeDelay.fit_priors(base, mf), "cosmology.omega_m": base["cosmology.omega_m"]}
    out = os.path.join(run.path, "fits", "image_plane+time_delay_omega_m-emcee")
    done = finished(out, s)
    if done:
        return done
    t0 = time.perf_counter()
    model, _ = build_model(run, POINT, mf, free=free)
    pre, _ = build_model(run, "source_plane", mf,
                         free={k: v for k, v in free.items() if k != "cosmology.h0"})
    found = search(model, presearch=pre, seed=seed, out=None if quiet else print)
    os.makedirs(out, exist_ok=True)
    res = EmceeSampler(nwalkers=s["nwalkers"], nsteps=s["nsteps"], converge=True, seed=seed,
                       check_every=CHECK_EVERY_OMEGA_M,
                       start=found.walkers(s["nwalkers"], model, seed=seed),
                       checkpoint=os.path.join(out, "checkpoint.h5"),
                       progress=not quiet).run(model)
    res.save(os.path.join(out, "results.h5"))
    with atomic_write(os.path.join(out, "fit.json")) as tmp:
        with open(tmp, "w") as fh:
            json.dump({"likelihood": POINT, "free": list(free), "start": "search", "seed": seed,
                       "seconds": time.perf_counter() - t0, "search_seconds": found.seconds,
                       "search_ncall": found.ncall}, fh, indent=1)
    return finished(out, s)


def figure(path, fits, truth):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.9))
    colors = {POINT_NAME: "C0", PIXEL_NAME: "C3", OM_NAME: "C2"}
    allh = np.concatenate([r["cosmology.h0"] for r in fits.values()])
    lo, hi = np.percentile(allh, [0.05, 99.95])
    bins = np.linspace(min(lo, truth) - 0.2, max(hi, truth) + 0.2, 90)
    for name, res in fits.items():
        n, _ = np.histogram(res["cosmology.h0"], bins=bins)
        ax[0].stairs(n / n.max(), bins, lw=1.5, color=colors[name], label=name)
    ax[0].axvline(truth, color="k", ls="--", lw=1, label=f"input H0 = {truth:g}")
    ax[0].set_xlabel("H0 [km/s/Mpc]")
    ax[0].set_ylabel("posterior (peak = 1)")
    ax[0].legend(fontsize=7)
    rows = [(f"this run: {n}" + ("" if r.converged else " (unconverged)"), h0_summary(r),
             colors[n]) for n, r in fits.items()]
    rows += [(f"CURLING II: {n}", v, "0.4") for n, v in PAPER.items()]
    for k, (label, (m, up, lo), c) in enumerate(rows):
        ax[1].errorbar([m], [k], xerr=[[lo], [up]], fmt="o", color=c, capsize=3)
    ax[1].axvline(truth, color="k", ls="--", lw=1)
    ax[1].set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=7)
    ax[1].set_xlabel("H0 [km/s/Mpc] (median, 16-84 %)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def record(res, seconds, nwalkers):
    """The table row of one fit: H0, the chain and its convergence verdict, the wall time of
    its last run (search and sampler; ``fit.json``) and the sampler's (``elapsed_s``: the last
    segment of a resumed chain)."""
    m, up, lo = h0_summary(res)
    d = res.diagnostics
    return {"h0": [m, up, lo], "seconds": seconds, "nwalkers": nwalkers,
            "nsteps": d.get("stopped_at", res.settings.get("nsteps")),
            "step_limit": res.settings.get("nsteps"), "burn": res.settings.get("burn"),
            "sampler_seconds": res.settings.get("elapsed_s"), "ncall": res.settings.get("ncall"),
            "tau": d.get("tau"), "n_tau": d.get("n_tau"),
            "converged": res.converged, "verdict": res.verdict,
            "acceptance": float(np.mean(res.acceptance_fraction))
            if res.acceptance_fraction is not None else None,
            "load_average": list(os.getloadavg())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="very short chains (a smoke run)")
    ap.add_argument("--out", default="time-delay-run", help="output directory")
    ap.add_argument("--seed", type=int, default=0, help="mock seed and sampler seed")
    ap.add_argument("--point-walkers", type=int, help="walkers of the point fits (default 32)")
    ap.add_argument("--point-steps", type=int,
                    help="step limit of the point fits, which stop when converged (default 60000)")
    ap.add_argument("--pixel-walkers", type=int, help="walkers of the pixelated fit (default 16)")
    ap.add_argument("--pixel-steps", type=int,
                    help="step limit of the pixelated fit (default 1500: with the search ~45 "
                         "min at ~90 ms a call); it stops earlier only if converged")
    ap.add_argument("--pixel-max-seconds", type=float,
                    help="stop the pixelated chain after this many seconds (it resumes from its "
                         "checkpoint when run again)")
    ap.add_argument("--pixel-search-iter", type=int,
                    help="Nelder-Mead iterations of the search on the pixelated likelihood, per "
                         "run (default 1500)")
    ap.add_argument("--skip-point", action="store_true", help="no time_delay + image_plane fit")
    ap.add_argument("--skip-pixelated", action="store_true", help="no time_delay + pixelated fit")
    ap.add_argument("--free-omega-m", action="store_true",
                    help="also the point fit with Omega_m free (the paper's second case)")
    ap.add_argument("--omega-m-steps", type=int,
                    help="step limit of the fit with Omega_m free (default: that of the point "
                         "fit), which stops when converged")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    s = SETTINGS["quick" if args.quick else "full"]
    point = dict(s["point"], **{k: v for k, v in (("nwalkers", args.point_walkers),
                                                  ("nsteps", args.point_steps)) if v})
    pixel = dict(s["pixel"], **{k: v for k, v in (("nwalkers", args.pixel_walkers),
                                                  ("nsteps", args.pixel_steps)) if v})
    # 9 parameters with Omega_m: emcee needs at least 18 walkers
    free_om = dict(point, nwalkers=max(point["nwalkers"], 18),
                   **({"nsteps": args.omega_m_steps} if args.omega_m_steps else {}))
    search_iter = args.pixel_search_iter or s["pixel_search_iter"]
    os.makedirs(args.out, exist_ok=True)
    d = os.path.join(args.out, "macs0138")
    if not os.path.isfile(os.path.join(d, "model.json")):
        if cli.main(["simulate", "macs0138", "--out", d, "--seed", str(args.seed),
                     "--no-figure"]) != 0:
            raise SystemExit("curling simulate failed")
    run = RunDir(d)
    fits, rows = {}, {}
    jobs = [(POINT_NAME, not args.skip_point, point, lambda: point_fit(run, point, args.seed,
                                                                        args.quiet)),
            (PIXEL_NAME, not args.skip_pixelated, pixel,
             lambda: pixel_fit(run, pixel, args.seed, search_iter, args.quiet,
                               args.pixel_max_seconds)),
            (OM_NAME, args.free_omega_m, free_om,
             lambda: free_omega_m_fit(run, free_om, args.seed, args.quiet))]
    for name, wanted, st, job in jobs:
        if not wanted:
            continue
        fits[name], seconds = job()
        rows[name] = record(fits[name], seconds, st["nwalkers"])
    if not fits:
        raise SystemExit("nothing to do: every fit was skipped")
    truth = float(run.truth["params"]["cosmology.h0"])  # for the comparison only
    table = {"input_h0": truth, "paper": {k: list(v) for k, v in PAPER.items()},
             "setting": "quick" if args.quick else "full", "fits": rows}
    for name, r in rows.items():
        m, up, lo = r["h0"]
        print(f"{name}: H0 = {m:.2f} +{up:.2f} -{lo:.2f} km/s/Mpc; {r['nwalkers']} walkers x "
              f"{r['nsteps']} steps, {r['verdict']} ({r['seconds']:.0f} s)")
    for k, (m, up, lo) in PAPER.items():
        print(f"CURLING II, {k}: H0 = {m:.2f} +{up:.2f} -{lo:.2f}")
    with atomic_write(os.path.join(args.out, "h0.json")) as tmp:
        with open(tmp, "w") as fh:
            json.dump(table, fh, indent=1)
    figure(os.path.join(args.out, "h0.png"), fits, truth)
    print(f"wrote {args.out}/h0.json and {args.out}/h0.png")
    if POINT_NAME in fits and PIXEL_NAME in fits:
        from curling.corner_plots import corner_compare
        corner_compare(fits[POINT_NAME], fits[PIXEL_NAME], labels=(POINT_NAME, PIXEL_NAME),
                       truths=run.truth["params"], params=fits[POINT_NAME].param_names,
                       path=os.path.join(args.out, "corner.png"))
        print(f"wrote {args.out}/corner.png")
    return table


if __name__ == "__main__":
    main()
