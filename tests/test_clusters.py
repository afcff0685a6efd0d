"""The mock clusters (SPEC 6): reproducibility, the modelling families, bad input."""
import numpy as np
import pytest

import curling
from curling.clusters.mock import FIELD, MU_OBSERVED, hudf_redshifts


@pytest.fixture(scope="module")
def a2744():
    return curling.clusters.load("a2744", seed=0)


def test_same_seed_same_catalogue_bitwise(a2744):
    again = curling.clusters.load("a2744", seed=0)
    for f, g in zip(a2744.images, again.images):
        assert np.array_equal(f.x, g.x) and np.array_equal(f.y, g.y) and f.z == g.z
    assert np.array_equal(a2744.mass["members"].x, again.mass["members"].x)


@pytest.fixture(scope="module")
def a2744_seed1():
    return curling.clusters.load("a2744", seed=1)


def test_different_seed_differs(a2744, a2744_seed1):
    other = a2744_seed1
    assert not np.array_equal(a2744.mass["members"].x, other.mass["members"].x)
    assert not np.array_equal(a2744.images.families[0].x, other.images.families[0].x)


def test_modelling_families(a2744):
    im = a2744.images
    assert len(im) == 3
    assert tuple(im.redshifts) == curling.clusters.spec("a2744").z_toy
    for fam, src in zip(im, a2744.modelling_sources):
        assert len(fam) >= 2                       # multiply imaged and observable
        obs = src.observable
        assert np.all(np.abs(src.image_mu[obs]) >= MU_OBSERVED)
        assert np.all(np.abs(src.image_x[obs]) <= FIELD)
        # true images solve the lens equation for the source
        bx, by = a2744.mass.ray_trace(src.image_x, src.image_y, src.z)
        assert np.allclose(bx, src.x, atol=1e-8) and np.allclose(by, src.y, atol=1e-8)
        # observed = true + N(0, 0.1")
        d = np.concatenate([fam.x - src.image_x[obs], fam.y - src.image_y[obs]])
        assert np.all(np.abs(d) < 0.6) and np.all(fam.sigma == 0.1)
    true = a2744.true_images
    assert true.n_images == im.n_images


def _noise(clusters):
    d = []
    for c in clusters:
        for fam, t in zip(c.images, c.true_images):
            d.extend(fam.x - t.x)
            d.extend(fam.y - t.y)
    d = np.array(d)
    return d


def test_noise_is_gaussian_with_sigma_0p1(a2744, a2744_seed1):
    d = _noise([a2744, a2744_seed1])
    assert abs(np.std(d) - 0.1) < 5 * 0.1 / np.sqrt(2 * d.size)
    assert abs(np.mean(d)) < 5 * 0.1 / np.sqrt(d.size)


@pytest.mark.slow
def test_noise_many_clusters():
    d = _noise([curling.clusters.load(n, seed=s) for n in curling.clusters.available()
                for s in range(3)])
    assert abs(np.std(d) - 0.1) < 4 * 0.1 / np.sqrt(2 * d.size)
    assert abs(np.mean(d)) < 4 * 0.1 / np.sqrt(d.size)


def test_hudf_redshifts_range():
    z = hudf_redshifts(5000, np.random.default_rng(0))
    assert z.min() >= 1.0 and z.max() <= 8.4
    assert 1.6 < np.median(z) < 2.6


def test_bad_input():
    with pytest.raises(ValueError, match="available: macs0416, a2744, macs1206, as1063"):
        curling.clusters.load("bullet")
    with pytest.raises(ValueError, match="n_families must be between 1 and 3"):
        curling.clusters.load("a2744", n_families=4)
    with pytest.raises(ValueError, match="ellipticity must be one of"):
        curling.clusters.load("a2744", ellipticity="axis_ratio")
    with pytest.raises(ValueError, match="at least 2 images"):
        curling.Family("1", 2.0, [0.0], [1.0])
    with pytest.raises(ValueError, match="redshift > 0"):
        curling.Family("1", None, [0.0, 1.0], [1.0, 2.0])


def test_pixel_image_save_and_read_back(a2744, tmp_path):
    img = a2744.pixel_image
    assert img.data.shape == (400, 400) and img.pixel_scale == 0.18
    again = curling.clusters.load("a2744", seed=0).pixel_image
    assert np.allclose(again.data, img.data, rtol=0, atol=1e-12)   # same seed, same image
    # the noise map's variance matches the scatter of (data - truth)
    truth = a2744.pixel_truth()
    pull = (img.data - truth) / img.noise
    assert abs(np.var(pull) - 1) < 0.02
    files = a2744.save(tmp_path, figure=False, all_sources=False)
    assert {p.rsplit("/", 1)[-1] for p in files} >= {"images.ecsv", "images.cat", "pixels.fits",
                                                      "truth.json"}
    back = curling.clusters.read(tmp_path)
    assert np.array_equal(back["pixel_image"].data, img.data)
    spec = curling.clusters.spec("a2744")
    cat = curling.io.read_images(tmp_path / "images.cat", reference=(spec.ra, spec.dec))
    for f, g in zip(cat, a2744.images):
        assert np.array_equal(f.x, g.x) and np.array_equal(f.y, g.y) and f.z == g.z
    for f, g in zip(back["images"], a2744.images):
        assert np.array_equal(f.x, g.x) and f.z == g.z
    assert back["truth"]["params"]["halo1.sigma"] == 515.0
    with pytest.raises(ValueError, match="no mock-cluster directory"):
        curling.clusters.read(tmp_path / "nope")


def test_images_sit_on_the_arc_peaks(a2744):
    """The finder's images of each source coincide with the brightness peaks of its arcs in a
    noise-free simulation (cut-outs of 0.03" pixels around each isolated image)."""
    from curling.simulate import render
    checked = 0
    for src in a2744.modelling_sources:
        sersic = src.sersic()
        for k, (x, y, mu) in enumerate(zip(src.image_x, src.image_y, src.image_mu)):
            others = np.hypot(np.delete(src.image_x, k) - x, np.delete(src.image_y, k) - y)
            if abs(mu) < 0.3 or others.min() < 2.0 or max(abs(x), abs(y)) > 34:
                continue
            img = render(a2744.mass, [sersic], (61, 61), 0.03, center=(x, y), subsample=3)
            i, j = np.unravel_index(np.argmax(img), img.shape)
            px = x + (j - 30) * 0.03
            py = y + (i - 30) * 0.03
            assert np.hypot(px - x, py - y) < 0.05, (src.z, x, y, mu, px, py)
            checked += 1
    assert checked >= 5


def test_source_behind_nothing_is_an_error(a2744):
    from curling.simulate import render
    bad = curling.Sersic(0.0, 0.0, 25.0, 0.5, 1.0, 0.8, 0.0, 0.3)  # z below the lens (0.4)
    with pytest.raises(ValueError, match="z_s must be > z_lens"):
        render(a2744.mass, [bad], (10, 10), 0.18)
