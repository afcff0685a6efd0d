"""examples/reproduce_paper.py: blind fits, the summary it writes, its resume, and the paper's
published numbers it compares with."""
import importlib.util
import json
import math
import pathlib
import warnings

import numpy as np
import pytest

import curling
from curling import paper

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"
NAMES = ("halo1.x", "halo1.y", "halo1.e", "halo1.theta", "halo1.r_core", "halo1.r_cut",
         "halo1.sigma", "cosmology.omega_m", "cosmology.w")


def _load():
    spec = importlib.util.spec_from_file_location("reproduce_paper",
                                                  EXAMPLES / "reproduce_paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _check_fit(v, setting):
    assert v["setting"] == setting
    # the chain made nwalkers * nsteps calls (plus the initial positions)
    assert v["ncall"] >= setting["nwalkers"] * setting["nsteps"]
    assert v["per_call_ms"] > 0 and v["wall_s"] > 0
    assert set(v["params"]) == set(NAMES)
    for p, d in v["params"].items():
        assert d["p16"] <= d["median"] <= d["p84"], p
        assert math.isfinite(d["pull"]), p
    for key in ("bias_best", "bias_median"):
        assert set(v[key]) == {"10", "1000"}
        assert all(b >= 0 and math.isfinite(b) for b in v[key].values())
    assert isinstance(v["converged"], bool)
    assert v["verdict"].startswith("converged" if v["converged"] else "unconverged")


def test_quick_run_is_blind_and_resumes(tmp_path, capsys):
    mod = _load()
    # the run directory without truth.json: the fits never read it (the comparisons rebuild
    # the input model from the cluster's name and seed)
    run = tmp_path / "a2744"
    curling.clusters.load("a2744", seed=0).save(run, figure=False, all_sources=False)
    (run / "truth.json").unlink()
    argv = ["--quick", "--no-figures", "--draws", "20", "--out", str(tmp_path)]
    with warnings.catch_warnings():
        s = mod.main(argv)
    first = capsys.readouterr().out
    assert first.count("fitted in") == 2 and "read back" not in first
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["clusters"].keys() == {"a2744"}
    assert set(on_disk["clusters"]["a2744"]) == {"image_plane", "source_plane"}
    for lk, v in on_disk["clusters"]["a2744"].items():
        _check_fit(v, mod.QUICK)
        meta = json.loads((run / "fits" / f"{lk}-emcee" / "fit.json").read_text())
        assert meta["start"] == "search" and meta["search"]["ncall"] > 0
        # the truth enters only the comparison: the inputs are the simulation's values
        truth = curling.clusters.load("a2744", seed=0).truth["params"]
        for p, d in v["params"].items():
            assert d["input"] == truth[p]
        # the enclosed mass of the fitted model against the input model's, integrated
        # independently: strong lensing pins M(<R) near the arcs to a few per cent even in a
        # short chain
        prof = v["mass_profile"]
        ratio = np.array(prof["median"]) / np.array(prof["truth"])
        r = np.array(prof["radii_arcsec"])
        assert np.all(np.abs(ratio[(r >= 10) & (r <= 40)] - 1) < 0.05), ratio
    assert set(on_disk["stacked"]) == {"image_plane", "source_plane"}
    # one cluster: the stacked posterior is that cluster's own (same median within a grid cell)
    for lk, st in on_disk["stacked"].items():
        d = on_disk["clusters"]["a2744"][lk]["params"]
        assert st["omega_m"]["median"] == pytest.approx(d["cosmology.omega_m"]["median"], abs=0.02)
        assert st["w"]["median"] == pytest.approx(d["cosmology.w"]["median"], abs=0.04)
    assert s["clusters"].keys() == on_disk["clusters"].keys()
    # atomic writes: no temporaries left
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".") or "tmp" in p.name]
    md = (tmp_path / "summary.md").read_text()
    assert f"{paper.MAGNIFICATION_BIAS['point'][1000.0]}" in md
    assert "| a2744 | image_plane |" in md and "quick" in md
    # resume: the finished fits are read back, the numbers are the same
    with warnings.catch_warnings():
        again = mod.main(argv)
    second = capsys.readouterr().out
    assert second.count("read back") == 2 and "fitted in" not in second
    for lk in ("image_plane", "source_plane"):
        a = again["clusters"]["a2744"][lk]["params"]
        b = on_disk["clusters"]["a2744"][lk]["params"]
        assert a == b


def test_options_are_checked():
    mod = _load()
    for argv in (["--pixelated-steps", "-1"], ["--pixelated-walkers", "4"],
                 ["--clusters", "nowhere"], ["--pixelated-search-maxiter", "0"]):
        with pytest.raises(SystemExit):
            mod.parse(argv)
    a = mod.parse(["--quick"])
    assert a.clusters == ["a2744"] and a.draws == 50 and a.pixelated_steps == 0
    assert a.pixelated_search_maxiter == 100 and mod.parse([]).pixelated_search_maxiter == 2000
    assert mod.parse([]).clusters == list(curling.clusters.available())


def test_paper_numbers():
    # the published values (Xie, Shan, Li et al. 2024, Sect. 4, Figs. 7 and 8)
    assert paper.MAGNIFICATION_BIAS == {"point": {10.0: 0.005, 1000.0: 0.4624},
                                        "pixelated": {10.0: 0.0007, 1000.0: 0.0009}}
    assert paper.COSMOLOGY["stacked point"] == {"omega_m": (0.28, 0.04), "w": (-0.97, 0.16)}
    assert paper.COSMOLOGY["pixelated"] == {"omega_m": (0.30, None), "w": (-1.0, None)}
    assert paper.RUN_TIME_HOURS["lenstool point"] == pytest.approx(9 + 48 / 60)
    assert paper.RUN_TIME_HOURS["pixelated"] == pytest.approx(25 + 34 / 60)
    assert paper.EMCEE_SETTING == {"nwalkers": 100, "nsteps": 10000, "burn": 3000}
    d = paper.as_dict()
    assert json.loads(json.dumps(d)) == d


@pytest.mark.slow
def test_quick_run_with_a_short_pixelated_chain(tmp_path):
    mod = _load()
    with warnings.catch_warnings():
        s = mod.main(["--quick", "--no-figures", "--draws", "20", "--likelihoods", "image_plane",
                      "--pixelated-steps", "6", "--pixelated-walkers", "18", "--out",
                      str(tmp_path)])
    v = s["clusters"]["a2744"]["pixelated"]
    _check_fit(v, {"nwalkers": 18, "nsteps": 6, "burn": 2})
    assert v["per_call_ms_measured"] > 0
    n = paper.EMCEE_SETTING["nwalkers"] * paper.EMCEE_SETTING["nsteps"]
    assert v["projected_paper_setting_h"] == pytest.approx(n * v["per_call_ms"] / 3.6e6)
    assert "Pixelated (a2744)" in (tmp_path / "summary.md").read_text()
