"""Selection and Iso+LineDD variation."""

from dataclasses import asdict

import numpy as np
import pytest

from daqd.config import ConfigError, from_dict
from daqd.qd.variation import VariationConfig, emit, iso_line, random_genotypes, select_uniform


def _parents(seed=0, b=500, g=36, low=0.0, high=1.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(low, high, (b, g)), rng.uniform(low, high, (b, g))


def test_offspring_stay_in_bounds_with_the_parents_shape():
    x, y = _parents()
    z = iso_line(x, y, np.random.default_rng(1), iso_sigma=0.5, line_sigma=2.0)
    assert z.shape == x.shape
    assert z.min() >= 0.0 and z.max() <= 1.0
    assert (z == 0.0).any() and (z == 1.0).any()  # large noise really is clipped
    w = iso_line(x, y, np.random.default_rng(1), low=0.2, high=0.8)
    assert w.min() >= 0.2 and w.max() <= 0.8


def test_same_seed_same_offspring():
    x, y = _parents()
    a = iso_line(x, y, np.random.default_rng(7))
    np.testing.assert_array_equal(a, iso_line(x, y, np.random.default_rng(7)))
    assert not np.array_equal(a, iso_line(x, y, np.random.default_rng(8)))


def test_zero_sigmas_return_the_first_parent():
    x, y = _parents()
    np.testing.assert_array_equal(iso_line(x, y, np.random.default_rng(0), iso_sigma=0.0, line_sigma=0.0), x)


def test_line_term_is_one_scalar_per_offspring_along_y_minus_x():
    # parents in the middle of the box and small noise: no clipping
    x, y = _parents(low=0.4, high=0.6)
    z = iso_line(x, y, np.random.default_rng(3), iso_sigma=0.0, line_sigma=0.2)
    step, line = z - x, y - x
    scale = (step * line).sum(axis=1, keepdims=True) / (line * line).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(step, scale * line, rtol=0, atol=1e-14)
    assert abs(scale.std() - 0.2) < 0.03
    assert abs(scale.mean()) < 0.03


def test_iso_term_is_isotropic_with_the_given_sigma():
    x, _ = _parents(low=0.4, high=0.6)
    z = iso_line(x, x, np.random.default_rng(4), iso_sigma=0.01, line_sigma=0.2)  # y == x: no line term
    noise = z - x
    assert abs(noise.std() - 0.01) < 0.001
    np.testing.assert_allclose(noise.std(axis=0), 0.01, rtol=0.2)


def test_mismatched_parents_raise():
    with pytest.raises(ValueError, match="parents"):
        iso_line(np.zeros((3, 2)), np.zeros((3, 3)), np.random.default_rng(0))


def test_select_uniform_with_replacement():
    ix, iy = select_uniform(10, 5000, np.random.default_rng(0))
    assert ix.shape == iy.shape == (5000,)
    assert set(ix) == set(iy) == set(range(10))
    assert not np.array_equal(ix, iy)
    ix1, _ = select_uniform(1, 4, np.random.default_rng(0))
    np.testing.assert_array_equal(ix1, 0)
    with pytest.raises(ValueError, match="empty"):
        select_uniform(0, 4, np.random.default_rng(0))


def test_emit_is_selection_then_iso_line():
    g = random_genotypes(50, 36, np.random.default_rng(0))
    sigmas = asdict(VariationConfig())
    z = emit(g, 200, np.random.default_rng(5), **sigmas)
    assert z.shape == (200, 36) and z.min() >= 0 and z.max() <= 1
    rng = np.random.default_rng(5)
    ix, iy = select_uniform(50, 200, rng)
    np.testing.assert_array_equal(z, iso_line(g[ix], g[iy], rng, **sigmas))
    np.testing.assert_array_equal(emit(g, 200, np.random.default_rng(5), iso_sigma=0.0, line_sigma=0.0), g[ix])


def test_random_genotypes():
    g = random_genotypes(1000, 36, np.random.default_rng(0))
    assert g.shape == (1000, 36) and g.min() >= 0.0 and g.max() < 1.0
    np.testing.assert_array_equal(g, random_genotypes(1000, 36, np.random.default_rng(0)))


def test_config_validation():
    assert VariationConfig() == VariationConfig(iso_sigma=0.01, line_sigma=0.2)
    assert from_dict(VariationConfig, {"line_sigma": 0}).line_sigma == 0.0
    for bad in ({"iso_sigma": -0.1}, {"line_sigma": -1}, {"sigma": 0.1}):
        with pytest.raises(ConfigError):
            from_dict(VariationConfig, bad)
