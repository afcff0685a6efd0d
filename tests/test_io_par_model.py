"""read_par -> Model, write_par from a Model, and chi2 parity with the Python-built model."""
import os

import numpy as np
import pytest

import curling
from curling.io import read_par, write_images, write_par

DATA = os.path.join(os.path.dirname(__file__), "data")


@pytest.fixture(scope="module")
def cluster():
    return curling.clusters.load("a2744", seed=0)


@pytest.mark.parametrize("forme,name", [(-1, "image_plane"), (0, "source_plane"),
                                        (4, "source_plane")])
def test_chi2_parity_with_python(cluster, tmp_path, forme, name):
    """The same model and catalogue as Lenstool files give the same lnL as built in Python."""
    spec = curling.clusters.spec("a2744")
    ref = (spec.ra, spec.dec)
    write_images(tmp_path / "images.cat", cluster.images, reference=ref)
    write_par(tmp_path / "model.par", cluster.mass, reference=ref, images_file="images.cat",
              forme=forme, sigpos=0.1)
    m = read_par(tmp_path / "model.par")
    assert m.ndim == 0
    opts = {"images": cluster.images}
    if name == "source_plane":
        opts["forme"] = forme
    py = curling.Model(cluster.mass, [(name, opts)])
    a, b = m.log_likelihood(()), py.log_likelihood(())
    assert np.isfinite(b)
    assert a == pytest.approx(b, rel=1e-10)


def test_free_parameters_and_round_trip(cluster, tmp_path):
    spec = curling.clusters.spec("a2744")
    ref = (spec.ra, spec.dec)
    model = curling.Model.paper_setting(cluster, likelihood="image_plane")
    write_images(tmp_path / "images.cat", cluster.images, reference=ref)
    best = dict(zip(model.param_names, model.theta_from(cluster.truth["params"])))
    best["halo1.sigma"] = 520.0
    write_par(tmp_path / "best.par", model, best, reference=ref, images_file="images.cat",
              forme=-1, sigpos=0.1)
    back = read_par(tmp_path / "best.par")
    assert back.param_names == model.param_names
    for n in model.param_names:
        p, q = model.priors[n], back.priors[n]
        assert type(p) is type(q) and p.bounds == pytest.approx(q.bounds, rel=1e-15)
    assert back.mass["halo1"].sigma == 520.0
    # read -> write -> read gives the same model
    write_par(tmp_path / "again.par", back, reference=ref, images_file="images.cat", forme=-1,
              sigpos=0.1)
    again = read_par(tmp_path / "again.par")
    assert again.param_names == back.param_names
    x, y = np.random.default_rng(0).uniform(-30, 30, (2, 200))
    a1 = back.mass.deflection(x, y, 3.0)
    a2 = again.mass.deflection(x, y, 3.0)
    assert np.array_equal(a1[0], a2[0]) and np.array_equal(a1[1], a2[1])
    th = model.theta_from(cluster.truth["params"])
    assert back.log_prob(th) == pytest.approx(model.log_prob(th), rel=1e-10)


def test_hand_written_file_gives_a_model():
    m = read_par(os.path.join(DATA, "lt_model.par"))
    assert "O1.x" in m.param_names and "cosmology.w" in m.param_names
    assert m.likelihoods[0].name == "image_plane"


def test_predicted_images_catalogue(cluster, tmp_path):
    """At the true model on the noise-free catalogue the predicted images are the true ones."""
    from curling.io import predicted_images, read_images, write_predicted_images
    pred = predicted_images(cluster.mass, cluster.true_images, mu_min=0.1)
    for (name, z, r), fam in zip(pred, cluster.true_images):
        assert name == fam.name and z == fam.z
        inside = (np.abs(r.x) <= 36) & (np.abs(r.y) <= 36)
        assert inside.sum() == len(fam)
        for x, y in zip(fam.x, fam.y):
            assert np.min(np.hypot(r.x - x, r.y - y)) < 1e-6
    spec = curling.clusters.spec("a2744")
    write_predicted_images(tmp_path / "pred.cat", cluster.mass, cluster.true_images,
                           reference=(spec.ra, spec.dec))
    back = read_images(tmp_path / "pred.cat", reference=(spec.ra, spec.dec))
    assert sum(len(f) for f in back) == sum(len(r) for _, _, r in pred)
