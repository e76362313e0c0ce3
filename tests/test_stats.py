"""Intervals and paired comparisons: known cases, ranges, seeding, and the paired
statistics on constructed per-seed records."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.stats import bootstrap_interval, paired_difference, paired_flags, ratio_interval, wilson


def test_wilson_known_cases():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-3), pytest.approx(0.7634, abs=1e-3))
    lo, hi = wilson(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-3) and hi == 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_bootstrap_stays_inside_the_range_where_a_t_interval_leaves_it():
    # 19 episodes complete the route and one stops at 20 %: mean 0.96, and a Student-t
    # interval reaches 1.04; the share cannot exceed 1
    completion = [1.0] * 19 + [0.2]
    m, lo, hi = bootstrap_interval(completion)
    assert m == pytest.approx(0.96) and 0.0 <= lo < m < hi <= 1.0
    # TTC: most episodes meet someone at 0 s, two never do (capped at 5 s): t goes below 0
    ttc = [0.0] * 18 + [5.0, 5.0]
    m, lo, hi = bootstrap_interval(ttc)
    assert m == pytest.approx(0.5) and 0.0 <= lo < m < hi <= 5.0


def test_bootstrap_known_cases():
    # {0, 1} data: a resample mean is Binomial(10, 0.5) / 10, whose 2.5 % and 97.5 %
    # quantiles are 0.2 and 0.8
    m, lo, hi = bootstrap_interval([0.0, 1.0] * 5)
    assert (m, lo, hi) == (0.5, pytest.approx(0.2), pytest.approx(0.8))
    # many roughly normal values: close to mean +- 1.96 sd / sqrt(n)
    x = np.random.default_rng(3).normal(10.0, 2.0, 400)
    m, lo, hi = bootstrap_interval(x)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1) and lo < m < hi
    # degenerate samples: the mean itself, or NaN without data
    assert bootstrap_interval([3.0]) == (3.0, 3.0, 3.0)
    assert bootstrap_interval([0.7, 0.7, 0.7]) == pytest.approx((0.7, 0.7, 0.7), abs=1e-12)
    assert all(np.isnan(v) for v in bootstrap_interval([]))


def test_bootstrap_is_seeded():
    x = np.random.default_rng(0).uniform(0.0, 1.0, 30)
    assert bootstrap_interval(x) == bootstrap_interval(list(x))
    assert bootstrap_interval(x, seed=1) != bootstrap_interval(x, seed=2)


def _flags(crashed_seeds, n=20):
    return [{"seed": s, "collision": s in crashed_seeds} for s in range(n)]


def test_paired_flags_count_discordant_seeds_and_give_the_exact_mcnemar_p():
    a, b = _flags({0, 1, 2, 3, 4, 5, 6, 9}), _flags({9})  # 7 seeds crash in a only, 1 in both, 0 in b only
    out = paired_flags(a, b)
    assert out == {"flag": "collision", "seeds": 20, "only_a": 7, "only_b": 0, "p_value": 2 / 2 ** 7}
    assert paired_flags(b, a)["only_b"] == 7 and paired_flags(b, a)["p_value"] == out["p_value"]  # symmetric
    even = paired_flags(_flags({0, 1}), _flags({2, 3}))  # 2 against 2: no evidence either way
    assert even["p_value"] == 1.0
    split = paired_flags(_flags({0, 1, 2}), _flags({3}))  # 3 vs 1 of 4: 2 * (1 + 4) / 16
    assert split["p_value"] == 10 / 16


def test_paired_flags_use_only_the_shared_seeds():
    a = _flags({0, 1}, n=4)
    b = [r for r in _flags({1}, n=4) if r["seed"] != 0]  # seed 0 missing from b
    out = paired_flags(a, b)
    assert out["seeds"] == 3 and out["only_a"] == 0 and out["only_b"] == 0 and out["p_value"] == 1.0


def test_ratio_interval_pools_episodes_and_stays_a_share():
    # 4 episodes: 1/1, 0/3, 2/2, 0/0 -> pooled 3/6, where the mean of the per-episode shares
    # would be (1 + 0 + 1) / 3: each user counts once, whichever episode it is in
    r, lo, hi = ratio_interval([1, 0, 2, 0], [1, 3, 2, 0])
    assert r == 0.5 and 0.0 <= lo < r < hi <= 1.0
    assert ratio_interval([1, 2], [2, 4]) == (0.5, 0.5, 0.5)  # every resample pools to 1/2
    assert all(np.isnan(v) for v in ratio_interval([0, 0], [0, 0]))
    assert ratio_interval([2], [4]) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError, match="two equal 1-D"):
        ratio_interval([1, 2], [3])


def test_ratio_interval_is_close_to_the_binomial_interval_for_one_user_per_episode():
    x = (np.random.default_rng(4).random(300) < 0.3).astype(float)
    r, lo, hi = ratio_interval(x, np.ones_like(x))
    wlo, whi = wilson(int(x.sum()), len(x))
    assert r == pytest.approx(x.mean()) and lo == pytest.approx(wlo, abs=0.015) and hi == pytest.approx(whi, abs=0.015)


def test_paired_difference_pairs_by_seed_and_cancels_the_shared_variation():
    rng = np.random.default_rng(7)
    base = rng.normal(50.0, 20.0, 200)  # the traffic of each seed: large spread shared by both runs
    a = {s: float(v + 1.0 + rng.normal(0, 0.5)) for s, v in enumerate(base)}
    b = {s: float(v) for s, v in enumerate(base)}
    out = paired_difference(a, b)
    assert out["seeds"] == 200 and out["mean"] == pytest.approx(1.0, abs=0.1)
    assert 0.8 < out["low"] < 1.0 < out["high"] < 1.2  # paired: excludes 0 ...
    _, mlo, mhi = bootstrap_interval(list(a.values()))
    _, blo, bhi = bootstrap_interval(list(b.values()))
    assert mlo < bhi and blo < mhi  # ... where the two marginal intervals overlap
    assert out["a_higher"] + out["b_higher"] == 200 and out["a_higher"] > 190


def test_paired_difference_skips_unshared_seeds_and_nan():
    out = paired_difference({0: 1.0, 1: 2.0, 2: float("nan"), 3: 5.0}, {0: 0.0, 1: 2.0, 2: 1.0, 4: 9.0})
    assert out["seeds"] == 2 and out["mean"] == 0.5 and out["a_higher"] == 1 and out["b_higher"] == 0
