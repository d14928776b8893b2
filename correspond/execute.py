"""Run a policy (a sequence of internal-model actions) with the pusher in the real physics."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from correspond.internal_model import InternalModel, primitive
from world.controllers import ControlError
from world.episode import Episode, run_episode, target_bins
from world.physics import Physics
from world.spec import SceneSpec


def task_reward(spec: SceneSpec, xy_m: np.ndarray, bin_index: np.ndarray) -> float:
    """Minus the summed horizontal distance of items to their nearest goal bin; 0 when every
    item lies in one of its goal bins (thesis ch. 7)."""
    total = 0.0
    for i, goals in enumerate(target_bins(spec)):
        if int(bin_index[i]) in goals:
            continue
        total += min(abs(float(xy_m[i, 0]) - spec.bins[k].x_m) for k in goals)
    return -total


def execute_policy(
    spec: SceneSpec, model: InternalModel, actions: Sequence[int], seed: int
) -> tuple[Episode, float]:
    """The pusher carries out `actions` from the scene's start; a primitive that cannot run
    from where things ended up (e.g. no item on that side) is skipped, as it would fail."""
    spacing = float(model.locations_x_m[1] - model.locations_x_m[0])
    names = model.action_names

    def script(physics: Physics, rng: np.random.Generator) -> Iterator[None]:
        for a in actions:
            if not 0 <= a < len(names):
                raise ValueError(f"action {a} is outside [0, {len(names) - 1}]")
            try:
                yield from primitive(physics, int(a), model.cart_x_m, spacing)
            except ControlError:
                continue

    episode = run_episode(spec, "pusher", script, seed)
    truth = episode.truth
    return episode, task_reward(spec, truth.xy_m[-1], truth.bin_index[-1])
