"""GNSS: exact when noiseless, configured bias, seeded determinism, the ego-frame transform."""

import numpy as np
import pytest

from coopdrive.sensors.config import GnssConfig
from coopdrive.sensors.gnss import Gnss, GnssFix

TRUE_POS, TRUE_HEAD = np.array([12.3456789, -98.7654321]), 0.123456789


def test_zero_noise_returns_the_truth_exactly(scene):
    gnss = Gnss(GnssConfig.exact(), np.random.default_rng(0))
    for t in (0.0, 0.5, 1.0):
        fix = gnss.measure(TRUE_POS, TRUE_HEAD, t, np.random.default_rng(1))
        assert np.array_equal(fix.position, TRUE_POS) and fix.heading == TRUE_HEAD
    snap = scene.snapshot([scene.car(3.0, 4.0, -2.5)])
    fix = gnss.measure_snapshot(snap, snap.ego_rows[0], np.random.default_rng(2))
    assert np.array_equal(fix.position, [3.0, 4.0]) and fix.heading == -2.5


def test_seeded_gnss_has_the_configured_bias():
    cfg = GnssConfig(position_sigma_m=0.5, heading_sigma_rad=0.02, position_bias_m=(1.0, -2.0), heading_bias_rad=0.05)
    gnss, rng = Gnss(cfg, np.random.default_rng(0)), np.random.default_rng(3)
    fixes = [gnss.measure(TRUE_POS, TRUE_HEAD, 0.1 * k, rng) for k in range(4000)]
    err = np.array([f.position for f in fixes]) - TRUE_POS
    np.testing.assert_allclose(err.mean(axis=0), [1.0, -2.0], atol=0.03)
    np.testing.assert_allclose(err.std(axis=0), [0.5, 0.5], rtol=0.05)
    assert np.mean([f.heading for f in fixes]) - TRUE_HEAD == pytest.approx(0.05, abs=0.002)


def test_same_seed_same_fixes_bit_for_bit():
    cfg = GnssConfig(position_bias_sigma_m=1.0, position_random_walk_m_per_sqrt_s=0.2, heading_sigma_rad=0.01)

    def fixes(seed):
        rng = np.random.default_rng(seed)
        gnss = Gnss(cfg, rng)
        return np.array([gnss.measure(TRUE_POS, TRUE_HEAD, 0.1 * k, rng).position for k in range(50)])

    np.testing.assert_array_equal(fixes(4), fixes(4))
    assert not np.array_equal(fixes(4), fixes(5))


@pytest.mark.parametrize("tau, expected_var", [(0.0, 0.3 ** 2 * 10.0), (2.0, 0.3 ** 2 * 2.0 / 2)])
def test_random_walk_and_gauss_markov_variance(tau, expected_var):
    cfg = GnssConfig(position_sigma_m=0.0, heading_sigma_rad=0.0, position_random_walk_m_per_sqrt_s=0.3,
                     random_walk_time_constant_s=tau)
    ends = []
    for seed in range(400):
        rng = np.random.default_rng(seed)
        gnss = Gnss(cfg, rng)
        for k in range(101):  # 10 s at 10 Hz
            fix = gnss.measure(TRUE_POS, TRUE_HEAD, 0.1 * k, rng)
        ends.append(fix.position - TRUE_POS)
    assert np.var(np.array(ends)) == pytest.approx(expected_var, rel=0.15)


def test_objects_to_ego_frame():
    fix = GnssFix(0.0, np.array([10.0, 0.0]), np.pi / 2, 0.0, 0.0)  # facing north
    pos, head, vel = fix.objects_to_ego(np.array([[10.0, 5.0], [5.0, 0.0]]), np.array([np.pi / 2, 0.0]),
                                        np.array([[0.0, 3.0], [2.0, 0.0]]))
    np.testing.assert_allclose(pos, [[5.0, 0.0], [0.0, 5.0]], atol=1e-12)  # ahead; to the left
    np.testing.assert_allclose(head, [0.0, -np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(vel, [[3.0, 0.0], [0.0, -2.0]], atol=1e-12)
