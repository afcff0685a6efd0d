"""Plugin discovery (entry points built by hand), the example plugin, errors."""
import math
import os
from importlib import metadata

import numpy as np
import pytest

from curling import plugins
from curling.data.images import Family, Images
from curling.mass import DPIE, MassModel
from curling.model import Model
from curling.parameters import Uniform

EXAMPLE = os.path.join(os.path.dirname(__file__), os.pardir, "examples", "plugin_example")
EP_VALUE = "curling_gaussian_prior_lk:GaussianConstraint"


@pytest.fixture
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(os.path.abspath(EXAMPLE))
    plugins.clear_cache()
    yield
    plugins.clear_cache()


@pytest.fixture
def fake_entry_points(monkeypatch, example_on_path):
    """importlib.metadata.entry_points returning a hand-built third-party entry point."""
    eps = {plugins.LIKELIHOOD_GROUP: [metadata.EntryPoint("gaussian_constraint", EP_VALUE,
                                                          plugins.LIKELIHOOD_GROUP),
                                      metadata.EntryPoint("broken", "no_such_module:X",
                                                          plugins.LIKELIHOOD_GROUP)],
           plugins.SAMPLER_GROUP: []}

    def entry_points(group=None):
        return eps.get(group, [])

    monkeypatch.setattr(plugins.metadata, "entry_points", entry_points)
    plugins.clear_cache()
    yield eps
    plugins.clear_cache()


def _small():
    mass = MassModel([DPIE("halo1", 0.0, 0.0, 0.3, 20.0, 2.0, 300.0, 900.0)], 0.3)
    r = mass.images(0.5, 0.3, 2.0)
    keep = np.abs(r.mu) >= 0.1
    imgs = Images([Family("1", 2.0, r.x[keep], r.y[keep])])
    return mass, imgs


def test_builtins_available():
    names = plugins.available_likelihoods()
    assert "image_plane" in names and "source_plane" in names
    from curling.likelihoods import ImagePlane
    _, imgs = _small()
    assert isinstance(plugins.get_likelihood("image_plane", {"images": imgs}), ImagePlane)


def test_third_party_entry_point(fake_entry_points):
    assert "gaussian_constraint" in plugins.available_likelihoods()
    lk = plugins.get_likelihood("gaussian_constraint",
                                {"parameter": "halo1.sigma", "mean": 900.0, "std": 10.0})
    assert lk.name == "gaussian_constraint"


def test_broken_entry_point_names_it(fake_entry_points):
    with pytest.raises(ImportError, match="broken.*no_such_module"):
        plugins.get_likelihood("broken")


def test_unknown_name_lists_installed_and_how_to_add():
    with pytest.raises(ValueError) as e:
        plugins.get_likelihood("pixelatd")
    msg = str(e.value)
    assert "pixelatd" in msg and "image_plane" in msg and "curling.likelihoods" in msg


def test_unknown_option_fails():
    _, imgs = _small()
    with pytest.raises(TypeError, match="polcy.*allowed"):
        plugins.get_likelihood("image_plane", {"images": imgs, "polcy": "strict"})


def test_objects_accepted_and_checked():
    _, imgs = _small()
    from curling.likelihoods import SourcePlane
    obj = SourcePlane(imgs)
    assert plugins.get_likelihood(obj) is obj
    with pytest.raises(TypeError, match="already constructed"):
        plugins.get_likelihood(obj, {"forme": 4})
    with pytest.raises(TypeError, match="log_likelihood"):
        plugins.get_likelihood(object())


def test_joint_likelihoods_add_and_nuisance(example_on_path):
    from curling_gaussian_prior_lk import GaussianConstraint
    mass, imgs = _small()
    pri = {"halo1.sigma": Uniform(500, 1500)}
    g = GaussianConstraint("halo1.sigma", 950.0, 20.0, nuisance_scale=True)
    joint = Model(mass, [("image_plane", {"images": imgs}), g], pri)
    alone = Model(mass, [("image_plane", {"images": imgs})], pri)
    assert joint.param_names == ("halo1.sigma", "gaussian_constraint.scale")
    t = np.array([900.0, 1.5])
    s = 20.0 * 1.5
    expect = alone.log_likelihood(t[:1]) - 0.5 * (50.0 / s) ** 2 - math.log(s) \
        - 0.5 * math.log(2 * math.pi)
    assert joint.log_likelihood(t) == pytest.approx(expect, rel=1e-12)
    assert joint.log_prob(np.array([900.0, 3.0])) == -math.inf  # scale outside LogUniform(0.5, 2)


def test_nan_likelihood_is_an_error():
    mass, imgs = _small()

    class Bad:
        name = "bad"
        nuisance = {}
        redshifts = ()

        def setup(self, context):
            pass

        def log_likelihood(self, state):
            return float("nan")

    m = Model(mass, [Bad()], {"halo1.sigma": Uniform(500, 1500)})
    with pytest.raises(ValueError, match="bad.*NaN"):
        m.log_prob(np.array([900.0]))


def test_samplers_missing_and_registered(fake_entry_points):
    mass, imgs = _small()
    m = Model(mass, [("source_plane", {"images": imgs})], {"halo1.sigma": Uniform(500, 1500)})
    with pytest.raises(ValueError, match="unknown sampler 'emcee'.*curling.samplers"):
        m.sample("emcee")
    calls = []

    def tiny(model, nsteps=1):
        calls.append((model, nsteps))
        return "done"

    plugins.register(plugins.SAMPLER_GROUP, tiny, name="tiny")
    try:
        assert m.sample("tiny", nsteps=3) == "done"
        assert calls == [(m, 3)]
    finally:
        plugins.unregister(plugins.SAMPLER_GROUP, "tiny")


# ------------------------------------------------------------------------------------------
# what a plugin class knows: how it is built for a cluster / a run, its kind, its settings
# ------------------------------------------------------------------------------------------
class _FakeCluster:
    """The attributes of a MockCluster that the likelihood builders read."""

    def __init__(self, images, pixel_image=None, sources=()):
        self.images = images
        self.pixel_image = pixel_image
        self.modelling_sources = sources
        self.truth = {"params": {"halo1.sigma": 900.0}}


def test_builtin_likelihoods_build_themselves_for_a_cluster():
    from curling.likelihoods import ImagePlane, SourcePlane
    _, imgs = _small()
    _, other = _small()
    c = _FakeCluster(imgs)
    for cls in (ImagePlane, SourcePlane):
        lk = cls.for_cluster(c)
        assert isinstance(lk, cls) and lk.images is imgs
        assert cls.for_cluster(c, {"images": other}).images is other
        assert plugins.likelihood_for_cluster(cls.name, c, None, {"images": other}).images is other
        assert cls.kind == "point"
    lk = ImagePlane.for_cluster(c, policy="strict")
    assert lk.policy == "strict"
    with pytest.raises(TypeError, match="polcy.*allowed"):
        ImagePlane.for_cluster(c, polcy="strict")


def test_pixelated_builds_itself_for_a_cluster():
    from curling.likelihoods.pixelated import Pixelated
    from curling.simulate import observe
    from curling.sources import Sersic
    mass, imgs = _small()
    src = Sersic(0.5, 0.3, 24.0, 0.3, 1.0, 0.8, 30.0, 2.0)

    class Source:
        def sersic(self):
            return src

    img = observe(mass, [src], (40, 40), 0.5, seed=1)
    c = _FakeCluster(imgs, img, [Source()])
    lk = Pixelated.for_cluster(c)
    assert lk.image is img and Pixelated.kind == "pixelated"
    other = observe(mass, [src], (40, 40), 0.5, seed=2)
    assert Pixelated.for_cluster(c, {"images": imgs, "pixel_image": other}).image is other


def test_plugin_without_for_cluster_says_so():
    from curling.likelihoods import Likelihood

    class Bare(Likelihood):
        name = "bare"

        def setup(self, context):
            pass

        def log_likelihood(self, state):
            return 0.0

    with pytest.raises(NotImplementedError, match="'bare'.*for_cluster"):
        Bare.for_cluster(_FakeCluster(None))

    class DuckTyped:
        name = "duck"

        def setup(self, context):
            pass

        def log_likelihood(self, state):
            return 0.0

    with pytest.raises(NotImplementedError, match="'duck'.*for_cluster"):
        plugins.likelihood_for_cluster(DuckTyped, _FakeCluster(None))


def test_samplers_carry_their_settings():
    from curling import runs
    from curling.samplers.dynesty import DynestySampler
    from curling.samplers.emcee import EmceeSampler
    assert EmceeSampler.SHORT == {"nwalkers": 24, "nsteps": 200000, "burn": None, "converge": True,
                                  "moves": "de", "reparam": "auto"}
    assert EmceeSampler.PAPER == {"nwalkers": 100, "nsteps": 10000, "burn": 3000}
    assert DynestySampler.SHORT == {"nlive": 60, "dlogz": 5.0}
    assert DynestySampler.PAPER == {"nlive": 500, "dlogz": 0.1}
    assert (EmceeSampler.checkpoint_name, DynestySampler.checkpoint_name) == \
        ("checkpoint.h5", "checkpoint.pkl")
    assert EmceeSampler.takes_start and not DynestySampler.takes_start
    assert plugins.sampler_class("emcee") is EmceeSampler
    # the run-directory views of the installed plugins
    assert runs.SHORT["emcee"] == EmceeSampler.SHORT and runs.PAPER["dynesty"] == \
        DynestySampler.PAPER
    assert set(runs.LIKELIHOODS) >= {"image_plane", "source_plane", "pixelated"}


@pytest.fixture
def example_registered(example_on_path):
    """The example plugin registered through a hand-built entry point (as if pip-installed)."""
    ep = metadata.EntryPoint("gaussian_constraint", EP_VALUE, plugins.LIKELIHOOD_GROUP)
    plugins.register(plugins.LIKELIHOOD_GROUP, ep)
    yield ep
    plugins.unregister(plugins.LIKELIHOOD_GROUP, "gaussian_constraint")


def test_example_plugin_through_fit_and_report(example_registered, tmp_path, capsys):
    """A third-party likelihood runs through 'curling fit' and 'curling report' by its name."""
    import json

    from curling.cli import main
    from curling.results import Results
    run = tmp_path / "run"
    assert main(["simulate", "macs1206", "--modelling-only", "--no-figure", "--out",
                 str(run)]) == 0
    assert main(["fit", "--help"]) == 0
    assert "gaussian_constraint" in capsys.readouterr().out
    assert main(["fit", str(run), "--likelihood", "gaussian_constraint", "--nwalkers", "20",
                 "--nsteps", "30", "--burn", "5", "--quiet"]) == 0
    fit_dir = run / "fits" / "gaussian_constraint-emcee"
    assert (fit_dir / "results.h5").exists() and (fit_dir / "checkpoint.h5").exists()
    res = Results.load(fit_dir / "results.h5")
    assert "halo1.sigma" in res.param_names and res.samples.shape[1] == 9
    meta = json.loads((fit_dir / "fit.json").read_text())
    assert meta["likelihood"] == "gaussian_constraint" and meta["n_log_prob"] is None
    assert main(["report", str(run), "--draws", "3"]) == 0
    numbers = json.loads((run / "report" / "numbers.json").read_text())
    assert numbers["gaussian_constraint-emcee"]["kind"] == "constraint"
    assert "## gaussian_constraint-emcee" in (run / "report" / "summary.md").read_text()

    class Bare:
        name = "bare"

        def setup(self, context):
            pass

        def log_likelihood(self, state):
            return 0.0

    plugins.register(plugins.LIKELIHOOD_GROUP, Bare)
    try:
        capsys.readouterr()
        assert main(["fit", str(run), "--likelihood", "bare", "--quiet"]) == 2
        assert "for_cluster" in capsys.readouterr().err
    finally:
        plugins.unregister(plugins.LIKELIHOOD_GROUP, "bare")
