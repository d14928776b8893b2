"""The pusher's internal model, explored in the physics."""

from __future__ import annotations

import numpy as np
import pytest

from correspond.config import InternalModelConfig
from correspond.internal_model import build_internal_model, cached_internal_model
from world.errors import ImitateError
from world.spec import BinSpec, ObjectSpec, PusherSpec, SceneSpec


def small_scene() -> SceneSpec:
    return SceneSpec(
        task="clean",
        bins=(BinSpec("bin_red", "red", 2.0),),
        objects=(ObjectSpec("ball", "ball", "blue", 1.3, 0.8805, 0.16),),
        pusher=PusherSpec(x_m=0.6),
    ).validate()


@pytest.fixture(scope="module")
def model():
    return build_internal_model(small_scene(), InternalModelConfig(n_locations=6),
                                np.random.default_rng(0))


def test_exploration_reaches_the_bin_and_keeps_a_consistent_table(model):
    n_loc = model.n_locations
    assert model.states[model.start].tolist()[0] == 0, "the cart starts at the left location"
    assert len(model.action_names) == n_loc + 4
    assert model.successors.shape == (model.n_states, n_loc + 4)
    assert (model.successors >= 0).all() and (model.successors < model.n_states).all()
    assert len({tuple(s) for s in model.states.tolist()}) == model.n_states
    in_bin = model.states[:, 1] >= n_loc
    assert in_bin.any(), "some push drops the ball into the pit"
    assert ((model.probabilities > 0) & (model.probabilities <= 1)).all()


def test_pushing_left_with_nothing_on_the_left_changes_nothing(model):
    push_left = model.action_names.index("push_left_1")
    start = model.start
    assert model.successors[start, push_left] == start


def test_driving_moves_only_the_cart_on_a_clear_path(model):
    start_state = model.states[model.start]
    move = model.action_names.index("move_0")
    nxt = model.states[model.successors[model.start, move]]
    assert nxt[0] == 0 and nxt[1] == start_state[1]


def test_same_seed_same_model_and_the_cache_round_trips(tmp_path):
    spec = small_scene()
    config = InternalModelConfig(n_locations=5, trials=2)
    a = cached_internal_model(spec, config, np.random.default_rng(1), tmp_path)
    b = cached_internal_model(spec, config, np.random.default_rng(99), tmp_path)
    assert len(list(tmp_path.glob("internal-*.npz"))) == 1
    assert np.array_equal(a.states, b.states) and np.array_equal(a.successors, b.successors)
    c = build_internal_model(spec, config, np.random.default_rng(1))
    assert np.array_equal(a.successors, c.successors)
    assert np.array_equal(a.probabilities, c.probabilities)


def test_bad_config_is_rejected():
    with pytest.raises(ImitateError, match="n_locations=2"):
        InternalModelConfig(n_locations=2).validate()
