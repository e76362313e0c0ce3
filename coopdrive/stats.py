"""Intervals and paired comparisons of per-episode figures.

Every interval is 95 % and stays inside the range its figure can take:

- :func:`wilson` - the Wilson score interval of a rate k/n;
- :func:`bootstrap_interval` - the seeded percentile bootstrap of a mean;
- :func:`ratio_interval` - the same bootstrap for a pooled ratio sum(num) / sum(den)
  over episodes (a share of road users, pooled over episodes of different sizes);
- :func:`paired_flags` - two runs on the same seeds (common random numbers), a yes/no
  outcome compared seed by seed: the discordant seeds and the exact McNemar p-value;
- :func:`paired_difference` - the same for a number: the mean of the per-seed
  differences with a paired bootstrap interval (resampling seeds, not runs).

Paired comparisons are what common random numbers buy: two policies driven on the same
seeds meet the same traffic, so their per-seed difference has far less variance than
either run, and an interval of the difference can exclude 0 where the two marginal
intervals overlap.
"""

from __future__ import annotations

import math
import statistics
from typing import Sequence

import numpy as np

CONFIDENCE = 0.95  # [1] level of every interval
BOOTSTRAP_RESAMPLES = 2000  # resamples per bootstrap interval: each end varies by ~0.06 standard errors
BOOTSTRAP_SEED = 0  # seed of the resampling: the same records give the same interval


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a rate k/n (both ends in [0, 1]); (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    z = statistics.NormalDist().inv_cdf(0.5 + confidence / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # at k = 0 (k = n) the end is 0 (1) exactly; rounding alone would leave 1e-17 there
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def paired_flags(a: list[dict], b: list[dict], key: str = "collision") -> dict:
    """Two runs on the same seeds compared episode by episode (common random numbers):
    how many seeds raised flag ``key`` in ``a`` only and in ``b`` only, and the exact
    two-sided McNemar p-value of that split (the binomial test of the discordant seeds
    against 1/2). Seeds present in only one run are left out."""
    by_seed = {r["seed"]: bool(r[key]) for r in b}
    pairs = [(bool(r[key]), by_seed[r["seed"]]) for r in a if r["seed"] in by_seed]
    only_a = sum(1 for x, y in pairs if x and not y)
    only_b = sum(1 for x, y in pairs if y and not x)
    n = only_a + only_b
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2 ** n if n else 0.5
    return {"flag": key, "seeds": len(pairs), "only_a": only_a, "only_b": only_b, "p_value": min(1.0, 2 * tail)}


def bootstrap_interval(x: Sequence[float], confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES,
                       seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """(mean, low, high): the percentile bootstrap interval of the mean of ``x``.

    Each resample's mean lies between ``min(x)`` and ``max(x)``, so the interval never
    leaves the range the values can take. The draws come from a generator seeded with
    ``seed``: the same values give the same interval. One sample, or all samples
    equal, give the mean itself; no samples give NaN.
    """
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if a.size < 2 or float(a.min()) == float(a.max()):
        return m, m, m
    means = _resample_means(a, resamples, seed)
    low, high = np.quantile(means, [(1 - confidence) / 2, (1 + confidence) / 2])
    # the resample means are means of values in [min, max]; clip only float rounding
    return m, float(max(low, a.min())), float(min(high, a.max()))


def _resample_means(a: np.ndarray, resamples: int, seed: int) -> np.ndarray:
    """(resamples,) means of ``a`` (n, ...) resampled along its first axis, drawn in
    chunks of about a million indices."""
    rng = np.random.default_rng(seed)
    out = np.empty((resamples,) + a.shape[1:])
    chunk = max(1, 2**20 // len(a))
    for start in range(0, resamples, chunk):
        stop = min(start + chunk, resamples)
        out[start:stop] = a[rng.integers(0, len(a), size=(stop - start, len(a)))].mean(axis=1)
    return out


def ratio_interval(num: Sequence[float], den: Sequence[float], confidence: float = CONFIDENCE,
                   resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """(ratio, low, high): the pooled ratio ``sum(num) / sum(den)`` over episodes and its
    percentile bootstrap interval, resampling episodes (pairs ``(num[i], den[i])``).

    For a share (0 <= num <= den) both ends stay in [0, 1]. Resamples whose
    denominator sums to 0 are left out; NaN throughout when ``sum(den)`` is 0.
    """
    n_ = np.asarray(num, dtype=np.float64)
    d_ = np.asarray(den, dtype=np.float64)
    if n_.shape != d_.shape or n_.ndim != 1:
        raise ValueError(f"num {n_.shape} and den {d_.shape}: expected two equal 1-D sequences")
    total = float(d_.sum()) if d_.size else 0.0
    if total == 0:
        return math.nan, math.nan, math.nan
    r = float(n_.sum()) / total
    if d_.size < 2:
        return r, r, r
    means = _resample_means(np.column_stack([n_, d_]), resamples, seed)
    ok = means[:, 1] > 0
    ratios = means[ok, 0] / means[ok, 1]
    low, high = np.quantile(ratios, [(1 - confidence) / 2, (1 + confidence) / 2])
    return r, float(min(low, r)), float(max(high, r))


def paired_difference(a: dict[int, float], b: dict[int, float], confidence: float = CONFIDENCE,
                      resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> dict:
    """``a`` minus ``b`` seed by seed (``{seed: value}`` each; seeds in only one are left
    out, and so are NaN values): the mean difference, its paired bootstrap interval, and
    how many seeds went each way."""
    seeds = sorted(s for s in a.keys() & b.keys() if not (math.isnan(a[s]) or math.isnan(b[s])))
    diff = np.array([a[s] - b[s] for s in seeds], dtype=np.float64)
    m, lo, hi = bootstrap_interval(diff, confidence, resamples, seed)
    return {"seeds": len(seeds), "mean": m, "low": lo, "high": hi,
            "a_higher": int((diff > 0).sum()), "b_higher": int((diff < 0).sum())}
