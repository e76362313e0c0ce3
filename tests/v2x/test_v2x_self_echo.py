"""The on-board unit's self-recognition: a received object on the ego's own box is its
echo and goes (``tokens.self_echo = "drop"``); "keep" leaves it in."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.tokens import (
    TOKEN_DIM,
    drop_self_echo,
    self_echo_rows,
    tokens_as_received,
)
from coopdrive.v2x.tokens import TokenFeature as T

LENGTH, WIDTH = 4.5, 1.8  # [m] the ego's box


def _tokens(*xy: tuple[float, float], rows: int = 4) -> tuple[np.ndarray, np.ndarray]:
    tokens = np.zeros((rows, TOKEN_DIM), np.float32)
    mask = np.zeros(rows, bool)
    for i, (x, y) in enumerate(xy):
        tokens[i, [T.X, T.Y]] = x, y
        tokens[i, T.LENGTH] = 4.0 + i  # tells the rows apart after they move up
        mask[i] = True
    return tokens, mask


def test_a_token_at_the_ego_origin_goes_and_one_5_m_ahead_stays():
    tokens, mask = _tokens((0.1, -0.2), (5.0 + LENGTH / 2 + 1.0, 0.0), (-8.0, 3.0))
    out, out_mask = drop_self_echo(tokens, mask, LENGTH, WIDTH, 1.0)
    assert out_mask.dtype == np.bool_ and out_mask.tolist() == [True, True, False, False]
    np.testing.assert_array_equal(out[:2], tokens[1:3])  # the others move up, in their order
    assert not out[2:].any() and out.dtype == np.float32 and out.shape == tokens.shape


def test_the_box_is_grown_by_the_margin_on_every_side():
    inside = [(LENGTH / 2 + 0.9, 0.0), (-(LENGTH / 2 + 0.9), 0.0), (0.0, WIDTH / 2 + 0.9), (0.0, -(WIDTH / 2 + 0.9))]
    outside = [(LENGTH / 2 + 1.1, 0.0), (0.0, WIDTH / 2 + 1.1), (5.0, 0.0)]
    assert self_echo_rows(_tokens(*inside)[0], LENGTH, WIDTH, 1.0).all()
    assert not self_echo_rows(_tokens(*outside)[0], LENGTH, WIDTH, 1.0)[:3].any()
    assert not self_echo_rows(_tokens((LENGTH / 2 + 0.5, 0.0))[0], LENGTH, WIDTH, 0.0)[0]


def test_dropping_is_idempotent_and_padding_stays_padding():
    tokens, mask = _tokens((0.0, 0.0), (20.0, 1.0))
    once = drop_self_echo(tokens, mask, LENGTH, WIDTH, 1.0)
    twice = drop_self_echo(*once, LENGTH, WIDTH, 1.0)
    np.testing.assert_array_equal(once[0], twice[0])
    np.testing.assert_array_equal(once[1], twice[1])
    # padding rows sit at the origin, inside the box: they stay masked, nothing else moves
    empty = drop_self_echo(np.zeros((3, TOKEN_DIM), np.float32), np.zeros(3, np.int8), LENGTH, WIDTH, 1.0)
    assert not empty[1].any() and empty[1].dtype == np.bool_


def test_keep_hands_the_tokens_on_as_they_came():
    tokens, mask = _tokens((0.0, 0.0), (20.0, 1.0))
    kept, kept_mask = tokens_as_received(tokens, mask.astype(np.int8), LENGTH, WIDTH, TokenConfig(self_echo="keep"))
    np.testing.assert_array_equal(kept, tokens)
    assert kept_mask.dtype == np.bool_ and kept_mask.tolist() == mask.tolist()
    dropped, dropped_mask = tokens_as_received(tokens, mask, LENGTH, WIDTH, TokenConfig())
    assert dropped_mask.sum() == 1 and dropped[0, T.X] == 20.0


@pytest.mark.parametrize("field, value, match", [("self_echo", "ignore", "self_echo='ignore'"),
                                                 ("self_echo_margin_m", -0.5, "self_echo_margin_m=-0.5")])
def test_bad_settings_are_named(field, value, match):
    with pytest.raises(ConfigError, match=match):
        TokenConfig(**{field: value})
