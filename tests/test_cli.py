"""The ``curling`` command line (curling.cli): the maps subcommand on a small grid, help texts
and error exits."""
import math

import numpy as np
import pytest

from curling.cli import SUBCOMMANDS, build_parser, main
from curling.clusters import available, mass_model, spec
from curling.io import read_fits_map
from curling.maps import Grid, convergence

SMALL = ["--size", "20", "--pixel-scale", "0.5"]


def test_maps_writes_fits_and_png(tmp_path, capsys):
    out = tmp_path / "maps"
    assert main(["maps", "A2744", *SMALL, "--zs", "3", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir())
    assert names == ["a2744_zs3_absmu.fits", "a2744_zs3_absmu.png", "a2744_zs3_kappa.fits",
                     "a2744_zs3_kappa.png", "a2744_zs3_mu.fits"]
    for n in names:
        assert n in stdout
    assert "Einstein radius:" in stdout and "done in" in stdout and "223 members" in stdout
    for n in ("a2744_zs3_kappa.png", "a2744_zs3_absmu.png"):
        assert (out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    g = Grid(size=20.0, pixel_scale=0.5)
    k = read_fits_map(out / "a2744_zs3_kappa.fits")
    mu = read_fits_map(out / "a2744_zs3_mu.fits")
    absmu = read_fits_map(out / "a2744_zs3_absmu.fits")
    assert k.data.shape == (40, 40) and k.grid == g
    assert np.array_equal(k.data, convergence(mass_model("a2744", seed=0), g, 3.0))
    assert np.array_equal(absmu.data, np.abs(mu.data))
    h = k.header
    assert h["CRVAL1"] == spec("a2744").ra and h["CRVAL2"] == spec("a2744").dec
    assert h["ZSOURCE"] == 3.0 and h["ZLENS"] == 0.4 and h["SEED"] == 0 and h["MEMBERS"] is True
    assert mu.header["QUANTITY"] == "mu" and absmu.header["QUANTITY"] == "absmu"


def test_maps_without_members_and_another_seed(tmp_path, capsys):
    out = tmp_path / "nm"
    assert main(["maps", "macs1206", *SMALL, "--no-members", "--out", str(out)]) == 0
    assert "no members" in capsys.readouterr().out
    assert read_fits_map(out / "macs1206_zs10_kappa.fits").header["MEMBERS"] is False


def test_unknown_cluster_lists_the_available_ones(tmp_path, capsys):
    assert main(["maps", "coma", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "unknown cluster 'coma'" in err
    for name in available():
        assert name in err
    assert not (tmp_path / "x").exists()


def test_output_path_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("not a directory")
    assert main(["maps", "a2744", *SMALL, "--out", str(f)]) != 0
    assert "not a directory" in capsys.readouterr().err
    assert main(["maps", "a2744", *SMALL, "--out", str(f / "sub")]) != 0
    assert "cannot create the output directory" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["maps", "a2744", "--zs", "0.3"], "--zs must be larger"),
    (["maps", "a2744", "--size", "-3"], "--size"),
    (["maps", "a2744", "--pixel-scale", "0"], "--pixel-scale"),
    (["maps", "a2744", "--size", "0.4", "--pixel-scale", "0.5"], "--size"),
    (["maps", "a2744", "--seed", "-1"], "--seed"),
    (["maps"], "CLUSTER"),
    (["nonsense"], "invalid choice"),
])
def test_bad_arguments_exit_with_status_2(tmp_path, capsys, argv, words):
    assert main([*argv, "--out", str(tmp_path / "y")] if len(argv) > 1 else argv) == 2
    assert words in capsys.readouterr().err


def test_help_explains_every_option(capsys):
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in top
    assert main(["maps", "--help"]) == 0
    text = capsys.readouterr().out
    for opt in ("--zs", "--size", "--pixel-scale", "--seed", "--out", "--no-members", "CLUSTER"):
        assert opt in text
    for name in available():
        assert name in text
    assert main([]) == 2  # no command: the help, on stderr
    assert "COMMAND" in capsys.readouterr().err


def test_every_option_has_a_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"curling {name}: option {action.dest} has no help"


def test_simulate_command(tmp_path, capsys):
    from curling.cli import main
    out = tmp_path / "sim"
    assert main(["simulate", "macs1206", "--modelling-only", "--no-figure", "--out", str(out)]) == 0
    for name in ("images.ecsv", "images.cat", "pixels.fits", "truth.json", "members.ecsv"):
        assert (out / name).exists()
    import curling
    back = curling.clusters.read(out)
    assert len(back["images"]) == 3 and back["pixel_image"].data.shape == (400, 400)
    assert main(["simulate", "coma", "--out", str(out)]) == 2
    assert "available clusters" in capsys.readouterr().err


def test_bench_command(capsys):
    from curling.cli import main
    assert main(["bench", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "A2744-like (230 lenses)" in out and "target" in out


def test_fit_command_errors(tmp_path, capsys):
    from curling.cli import main
    assert main(["fit", str(tmp_path / "none")]) == 2
    assert "not a run directory" in capsys.readouterr().err


def test_fit_and_report_commands(tmp_path, capsys):
    """simulate -> fit (a tiny chain) -> report, and the fit resumes from its checkpoint."""
    import json

    from curling.cli import main
    run = tmp_path / "run"
    assert main(["simulate", "a2744", "--modelling-only", "--no-figure", "--out", str(run)]) == 0
    args = ["fit", str(run), "--likelihood", "source_plane", "--nwalkers", "20", "--nsteps",
            "12", "--burn", "2", "--quiet"]
    assert main(args) == 0
    fit_dir = run / "fits" / "source_plane-emcee"
    assert (fit_dir / "results.h5").exists() and (fit_dir / "checkpoint.h5").exists()
    meta = json.loads((fit_dir / "fit.json").read_text())
    assert meta["options"]["nsteps"] == 12
    # the best sample's positive chi2 (squared normalised residuals) next to its ln L
    assert 0.0 <= meta["chi2_best"] < math.inf and math.isfinite(meta["lnL_best"])
    assert main(["report", str(run), "--draws", "5"]) == 0
    summary = (run / "report" / "summary.md").read_text()
    assert "unconverged" in summary and "bias at mu = 10" in summary
    assert "best sample" in summary and "chi2 = " in summary
    assert (run / "report" / "source_plane-emcee_mass_profile.png").exists()
    capsys.readouterr()
    assert main(["fit", str(run), "--sampler", "emcee", "--nlive", "10"]) == 2
    assert "do not apply" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2


def test_fits_are_deterministic_for_a_seed(tmp_path):
    """Two run directories from the same seed give bit-identical chains."""
    import numpy as np

    from curling.cli import main
    from curling.results import Results
    chains = []
    for k in range(2):
        run = tmp_path / f"run{k}"
        assert main(["simulate", "macs1206", "--modelling-only", "--no-figure", "--out",
                     str(run), "--seed", "3"]) == 0
        assert main(["fit", str(run), "--likelihood", "source_plane", "--nwalkers", "20",
                     "--nsteps", "8", "--burn", "2", "--seed", "5", "--quiet"]) == 0
        chains.append(Results.load(run / "fits" / "source_plane-emcee" / "results.h5"))
    assert np.array_equal(chains[0].samples, chains[1].samples)
    assert np.array_equal(chains[0].log_prob, chains[1].log_prob)


def test_blind_map_start(tmp_path):
    """--start map finds a finite image-plane start without knowing the truth."""
    import numpy as np

    from curling.cli import main
    from curling.runs import RunDir, _map_start, build_model
    run = tmp_path / "run"
    assert main(["simulate", "a2744", "--modelling-only", "--no-figure", "--out", str(run)]) == 0
    model, cluster = build_model(run, "image_plane")
    fit = _map_start(RunDir(run), model, "image_plane", seed=1)
    assert np.isfinite(model.log_prob(fit.theta))
    # the blind MAP is at least as good as the input model on these noisy data
    truth = model.theta_from(RunDir(run).truth["params"])
    assert model.log_prob(fit.theta) >= model.log_prob(truth) - 5


def test_map_start_follows_the_presearch_chain(tmp_path, monkeypatch):
    """--start map for a pixelated fit: the multi-start fit on the source plane, then refined on
    the image plane, then on the pixels, each from the previous optimum (the pixelated mode is
    reached from the image-plane optimum, not from the source plane's)."""
    from types import SimpleNamespace

    from curling import optimize
    from curling.cli import main
    from curling.runs import RunDir, _map_start, build_model
    run = tmp_path / "run"
    assert main(["simulate", "a2744", "--modelling-only", "--no-figure", "--out", str(run)]) == 0
    truth = RunDir(run).truth["params"]
    calls = []

    def fake_find_map(model, nstart=8, seed=None, x0=None, **kw):
        names = [type(lk).__name__ for lk in model.likelihoods]
        theta = model.theta_from(truth) if x0 is None else np.asarray(x0, float) + 1e-6
        calls.append((names, nstart, None if x0 is None else np.asarray(x0, float)))
        return SimpleNamespace(theta=theta)

    monkeypatch.setattr(optimize, "find_map", fake_find_map)
    model, _ = build_model(run, "pixelated")
    fit = _map_start(RunDir(run), model, "pixelated", seed=1)
    assert [c[0] for c in calls] == [["SourcePlane"], ["ImagePlane"], ["Pixelated"]]
    assert [c[1] for c in calls] == [8, 0, 0]
    # each refinement starts from the previous stage's optimum
    assert np.allclose(calls[2][2], calls[1][2] + 1e-6)
    assert np.allclose(fit.theta, calls[2][2] + 1e-6)
