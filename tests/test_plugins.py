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
