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


def test_own_cluster(tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = _load("own_cluster").main(tmp_path, quick=True)
    out = capsys.readouterr().out
    assert "3 families" in out and "30 members" in out
    assert results.ndim == 7
    for name in ("images.cat", "members.cat", "results.h5", "best.par"):
        assert (tmp_path / name).stat().st_size > 0
    from curling.io.par_model import parse_par
    back = parse_par(tmp_path / "best.par").mass_model()
    # the .par holds the best fit: its halo is the best-fit halo (independent of the writer's
    # formatting: the parameters read back through the parser)
    for k, v in results.best_fit.items():
        comp, _, par = k.partition(".")
        if comp == "halo":
            assert abs(float(back["halo"].params[par]) - v) <= 1e-9 * max(1.0, abs(v)), k
