"""The pick-object dispatch table (datagen.render.objects.KINDS): every kind draws, deterministically,
and the kind lists are the table's."""
from __future__ import annotations

import numpy as np
import pytest

from datagen.render.draw import Light
from datagen.render.objects import KINDS, LONG_KINDS, SIDE_KINDS, TOP_KINDS, UPRIGHT_KINDS, draw_top, draw_upright

LIGHT = Light.from_angles(30.0, 60.0)


@pytest.mark.parametrize("kind", TOP_KINDS)
def test_every_top_kind_draws_a_sprite_with_its_params(kind: str) -> None:
    sprite, height, params = draw_top(kind, np.random.default_rng(3), LIGHT, 40.0, 40.0, 30.0, 18.0, 20.0)
    again, _, params_again = draw_top(kind, np.random.default_rng(3), LIGHT, 40.0, 40.0, 30.0, 18.0, 20.0)
    assert sprite.alpha.sum() > 30 and 0 <= sprite.alpha.min() and sprite.alpha.max() <= 1
    assert params["kind"] == kind and params["center"] == [40.0, 40.0] and height == KINDS[kind].height * 18.0
    assert np.array_equal(sprite.color, again.color) and np.array_equal(sprite.alpha, again.alpha) and params == params_again


@pytest.mark.parametrize("kind", UPRIGHT_KINDS)
def test_every_upright_kind_stands_on_its_base(kind: str) -> None:
    sprite, params = draw_upright(kind, np.random.default_rng(4), LIGHT, 50.0, 80.0, 50.0, 14.0, 5.0)
    assert params["kind"] == kind and params["base"] == [50.0, 80.0]
    rows = np.nonzero(sprite.alpha.sum(axis=1) > 0.5)[0] + sprite.y0
    assert rows.max() <= 80 + 4 and rows.min() < 80 - 25  # it rises from the base point


def test_the_kind_lists_come_from_the_table_and_unknown_kinds_are_named() -> None:
    assert set(TOP_KINDS) | set(UPRIGHT_KINDS) == set(KINDS)
    assert set(SIDE_KINDS) == {"cup", "mug", "glass", "can"} <= set(TOP_KINDS)
    assert {"pen", "utensil"} <= set(LONG_KINDS) & set(UPRIGHT_KINDS)
    with pytest.raises(ValueError, match="'bread'"):
        draw_top("bread", np.random.default_rng(0), LIGHT, 10.0, 10.0, 8.0, 8.0, 0.0)  # upright only
    with pytest.raises(ValueError, match="'egg'"):
        draw_upright("egg", np.random.default_rng(0), LIGHT, 10.0, 10.0, 8.0, 8.0, 0.0)
