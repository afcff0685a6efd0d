"""The examples in examples/ run as written."""
import importlib.util
import pathlib
import warnings

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_first_model(tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _load("first_model").main(tmp_path)
    assert (tmp_path / "magnification.png").stat().st_size > 10_000
    assert "Einstein radius" in capsys.readouterr().out


import pytest  # noqa: E402


@pytest.mark.slow
def test_reproduce_paper_quick_one_cluster(tmp_path):
    mod = _load("reproduce_paper")
    mod.main(["--quick", "--clusters", "a2744", "--likelihoods", "source_plane", "--out",
              str(tmp_path), "--draws", "5"])
    text = (tmp_path / "paper.md").read_text()
    assert "Stacked cosmology" in text and "a2744" in text
    assert (tmp_path / "a2744" / "report" / "summary.md").exists()
