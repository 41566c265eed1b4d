"""The open-loop controller's signals and the tasks' formulas on synthetic trajectories."""

import math

import numpy as np
import pytest

from daqd import tasks
from daqd.hexapod import controller
from daqd.trajectory import POS, ROTVEC, STATE_DIM, T


def test_kernel_is_normalised_21_taps():
    assert controller.KERNEL.shape == (21,)
    assert controller.KERNEL.sum() == pytest.approx(1.0, abs=1e-12)


def test_duty_half_phase_zero_is_high_then_low():
    s = controller.signal(1.0, 0.0, 0.5)
    assert s.shape == (100,)
    assert s[25] > 0.99 and s[75] < -0.99


def test_duty_sets_the_high_samples():
    # away from the 21-tap smoothing window of either edge the square wave is untouched
    s = controller.signal(0.7, 0.0, 0.3)  # high for samples 0..29
    np.testing.assert_allclose(s[10:20], 0.7)
    np.testing.assert_allclose(s[40:90], -0.7)


def test_amplitude_bounds_the_signal():
    rng = np.random.default_rng(0)
    a, ph, d = rng.uniform(size=(3, 200))
    s = controller.signals(a, ph, d)
    assert (np.abs(s) <= a[:, None] + 1e-12).all()


@pytest.mark.parametrize("phase", [0.0, 0.237, 0.5, 0.999])
def test_phase_is_a_left_shift(phase):
    base = controller.signal(0.8, 0.0, 0.4)
    np.testing.assert_array_equal(controller.signal(0.8, phase, 0.4), np.roll(base, -int(np.floor(100 * phase))))


def _leg_params(coxa, leg):
    return np.tile(np.r_[coxa, leg], 6)


def test_targets_femur_equals_tibia_and_coxa_sign():
    params = _leg_params((1.0, 0.0, 0.5), (0.6, 0.3, 0.7))
    tg = controller.targets(params)
    assert tg.shape == (T, 18)
    np.testing.assert_array_equal(tg[:, 1::3], tg[:, 2::3])
    # coxa = -pi/8 * signal: negative while its square wave is high
    np.testing.assert_allclose(tg[:100, 0], -controller.COXA_RANGE * controller.signal(1.0, 0.0, 0.5))
    assert tg[25, 0] < 0
    np.testing.assert_allclose(tg[:100, 1], controller.LEG_RANGE * controller.signal(0.6, 0.3, 0.7))


def test_targets_have_a_one_second_period_and_batch():
    rng = np.random.default_rng(1)
    params = rng.uniform(size=(3, 36))
    tb = controller.targets_batch(params)
    np.testing.assert_array_equal(tb[:, :100], tb[:, 100:200])
    np.testing.assert_array_equal(tb[1], controller.targets(params[1]))


def _states(final_xy=(0.0, 0.0), final_yaw=0.0, batch=()):
    s = np.zeros((*batch, T + 1, STATE_DIM))
    s[..., -1, POS.start : POS.start + 2] = final_xy
    s[..., -1, ROTVEC.start + 2] = final_yaw
    return s


def test_omni_fitness_zero_on_the_arc():
    # the arc from the origin tangent to x through (1, 1) ends heading pi/2
    assert tasks.omni_fitness(_states((1.0, 1.0), np.pi / 2)) == pytest.approx(0.0, abs=1e-12)
    assert tasks.omni_fitness(_states((1.0, 1.0), 0.0)) == pytest.approx(-np.pi / 2)
    # the wrap: -pi/2 at (-1, 1), so a heading of 3*pi/2 is also exact
    assert tasks.omni_fitness(_states((-1.0, 1.0), 1.5 * np.pi)) == pytest.approx(0.0, abs=1e-12)


def test_omni_descriptor_maps_the_3m_square_to_unit():
    np.testing.assert_allclose(tasks.omni_descriptor(_states((1.5, -1.5))), [1.0, 0.0])
    np.testing.assert_allclose(tasks.omni_descriptor(_states((0.0, 0.0))), [0.5, 0.5])


def test_forward_descriptor_fractions():
    s = np.zeros((T + 1, STATE_DIM))
    s[:150, ROTVEC.start] = 0.1  # roll up for the first half, then down
    s[150:, ROTVEC.start] = -0.1
    s[:, ROTVEC.start + 2] = 0.1  # yaw always above the threshold
    s[:, ROTVEC.start + 1] = 0.5 * tasks.FORWARD_THRESHOLD  # pitch inside the dead band
    s[-1, POS.start] = 0.42
    np.testing.assert_allclose(tasks.forward_descriptor(s), [0.5, 0.5, 0, 0, 1, 0])
    assert tasks.forward_fitness(s) == pytest.approx(0.42)


def test_tasks_vectorise_over_leading_dims():
    rng = np.random.default_rng(2)
    s = rng.normal(scale=0.5, size=(2, 3, T + 1, STATE_DIM))
    for name in ("omni", "forward"):
        task = tasks.get_task(name)
        d, f = task.evaluate(s)
        assert d.shape == (2, 3, task.descriptor_dim) and f.shape == (2, 3)
        for e in range(2):
            for b in range(3):
                np.testing.assert_array_equal(d[e, b], task.descriptor(s[e, b]))
                np.testing.assert_array_equal(f[e, b], task.fitness(s[e, b]))


def test_unknown_task_is_named():
    with pytest.raises(ValueError, match="unknown task 'sideways'"):
        tasks.get_task("sideways")


def test_arctan2_takes_the_c_library_for_float64_and_integers_and_numpy_for_float32():
    """The simulator's float64 states and integer inputs go through math.atan2, bit for bit
    on every CPU; imagined float32 states keep numpy's float32 arctan2 and dtype."""
    rng = np.random.default_rng(3)
    y, x = rng.normal(size=(2, 50))
    got = tasks.arctan2(y, x)
    assert got.dtype == np.float64 and got.shape == (50,)
    assert [float(v) for v in got] == [math.atan2(a, b) for a, b in zip(y, x)]
    # pairs whose numpy AVX-512 arctan2 is a bit off the C library's (an AMD EPYC, numpy 2.4)
    iy, ix = np.array([-650, 825, -194, -990, -233, -79, 0, 3]), np.array([-799, -971, -133, 298, 71, -347, -1, 0])
    ints = tasks.arctan2(iy, ix)
    assert ints.dtype == np.float64
    assert list(ints) == [math.atan2(a, b) for a, b in zip(iy.tolist(), ix.tolist())]
    single = tasks.arctan2(y.astype(np.float32), x.astype(np.float32))
    assert single.dtype == np.float32
    np.testing.assert_array_equal(single, np.arctan2(y.astype(np.float32), x.astype(np.float32)))
