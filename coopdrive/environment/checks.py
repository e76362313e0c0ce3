"""The environment's input checks: a seed for ``reset`` and an action for ``step``.

A wrong argument is refused with :class:`EnvInputError` naming the argument (the seed,
or the agent whose action it is) and what is allowed, before the world moves. Numpy
would otherwise answer in its own words (``SeedSequence`` on ``-1``), or accept what it
should not (``True`` as seed 1, a string-dtype array parsed as numbers, the real part
of a complex array).

What an action may be: a numpy array of real numbers (any integer or float dtype), or a
(nested) list or tuple of real numbers, of exactly the space's shape. Either is
converted to float64 exactly as before, so a list of lists gives the same episode as the
equal array. Bools, strings, complex numbers, dicts and ragged lists are refused.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from gymnasium import spaces

REAL_KINDS = "iuf"  # numpy dtype kinds an action may have: signed, unsigned integers, floats


class EnvInputError(ValueError, TypeError):
    """A seed or an action the environment does not accept. Both a ValueError and a
    TypeError, so code that catches either (as the Gymnasium/PettingZoo ecosystem does
    for bad arguments) catches it."""


def checked_seed(seed: Any) -> int | None:
    """``seed`` as ``reset`` uses it: None, or a non-negative int (numpy integers too)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
        raise EnvInputError(f"reset(seed={seed!r}): seed must be None or a non-negative int, "
                            f"not {type(seed).__name__}")
    if seed < 0:
        raise EnvInputError(f"reset(seed={seed!r}): seed must be None or a non-negative int")
    return int(seed)


def describe_space(space: spaces.Box) -> str:
    """A Box in words: shape, dtype and bounds (per row where every row has the same)."""
    low, high = space.low, space.high
    if np.all(low == low.flat[0]) and np.all(high == high.flat[0]):
        bounds = f"each in [{low.flat[0]:g}, {high.flat[0]:g}]"
    elif low.ndim == 2 and np.all(low == low[0]) and np.all(high == high[0]):
        cols = ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(low[0], high[0]))
        bounds = f"columns in {cols}"
    else:
        bounds = f"in [{low.min():g}, {high.max():g}]"
    return f"Box of shape {space.shape}, dtype {space.dtype}, {bounds}"


def checked_action(agent: str, action: Any, space: spaces.Box) -> np.ndarray:
    """``action`` as a float64 array of ``space``'s shape, all finite (not yet clamped);
    otherwise :class:`EnvInputError` naming ``agent`` and the space."""
    expected = f"expected a {describe_space(space)}"  # every message ends with the space
    if isinstance(action, (np.ndarray, list, tuple)) or hasattr(action, "__array__"):
        try:
            a = np.asarray(action)
        except (ValueError, TypeError) as e:  # ragged nested lists
            raise EnvInputError(f"action of {agent} is not an array ({e}); {expected}") from None
    else:
        raise EnvInputError(f"action of {agent} is a {type(action).__name__}; {expected}")
    if a.dtype.kind not in REAL_KINDS:
        raise EnvInputError(f"action of {agent} has dtype {a.dtype} (not real numbers); {expected}")
    if a.shape != space.shape:
        raise EnvInputError(f"action of {agent} has shape {a.shape}; {expected}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise EnvInputError(f"action of {agent} contains NaN or inf: {a.tolist()}; {expected}")
    return a
