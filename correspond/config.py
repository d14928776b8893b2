"""Configs of the correspondence stage: frozen, validated once at entry, written into the
recording. Kept free of torch and pymunk so the command line can build its parser quickly."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from world.errors import ImitateError
from world.fields import Rule, Rules, check_fields

MAX_ITEMS = 3  # items of a layout the pusher learns on: its model has L**(items + 1) states

MAX_LOCATIONS = 60


@dataclass(frozen=True)
class InternalModelConfig:
    n_locations: int = 10
    trials: int = 1
    perturbation_m: float = 0.01
    max_states: int = 20000

    FIELDS: ClassVar[Rules] = {
        "n_locations": Rule(3, MAX_LOCATIONS),
        "trials": Rule(1, 20),
        "perturbation_m": Rule(0.0, 0.05, "m"),
        "max_states": Rule(1, 200_000),
    }

    def validate(self) -> InternalModelConfig:
        check_fields(self)
        return self



UPDATES = ("thesis", "ranking", "mmp", "none")  # none: D stays as it starts (an ablation)
DISTANCES = ("net", "hand")  # hand: the summed |x| difference, nothing learned (an ablation)


@dataclass(frozen=True)
class LearnConfig:
    iterations: int = 100
    update: str = "thesis"
    exploration_sigma: float = 0.5
    margin: float = 0.1
    step_fraction: float = 0.5
    learning_rate: float = 0.01
    train_steps: int = 150
    # `mmp`: the subgradient step alpha_0 (alpha_t = alpha_0 / sqrt(t + 1), t < train_steps)
    # and lambda of the L2 term on D's parameters.
    mmp_step_size: float = 1.0
    regularisation: float = 1e-3
    hidden: int = 32
    stop_after_solved: int = 0  # stop once exploitation earned 0 this many times in a row
    # A* led by `correspond.search.layer_min_heuristic`: admissible, so the same path costs,
    # with far fewer nodes settled on large models (docs/results.md has the figures).
    layer_heuristic: bool = False
    # Execute the learned policy closed loop (`correspond.execute.execute_replanning`): read the
    # state back after each primitive and search the rest again where it is not the planned one.
    closed_loop: bool = False
    # Ablations: D without the difference features of `correspond.features`, or a hand-made D.
    difference_features: bool = True
    distance: str = "net"

    FIELDS: ClassVar[Rules] = {
        "iterations": Rule(1, 10_000),
        "update": Rule(choices=UPDATES),
        "exploration_sigma": Rule(0.0, 10.0, open_lo=True),
        "margin": Rule(0.0, 100.0),
        "step_fraction": Rule(0.0, 1.0, open_lo=True),
        "learning_rate": Rule(0.0, 1.0, open_lo=True),
        "train_steps": Rule(1, 100_000),
        "mmp_step_size": Rule(0.0, 100.0, open_lo=True),
        "regularisation": Rule(0.0, 10.0),
        "hidden": Rule(1, 4096),
        "stop_after_solved": Rule(0, 10_000),
        "layer_heuristic": Rule(doc="lead A* by the layer-minimum heuristic"),
        "closed_loop": Rule(doc="execute the learned policy closed loop, replanning"),
        "difference_features": Rule(doc="give D the per-item differences as features"),
        "distance": Rule(choices=DISTANCES),
    }

    def validate(self) -> LearnConfig:
        check_fields(self)
        if self.distance == "hand" and self.update != "none":
            raise ImitateError(f"LearnConfig.distance='hand' has nothing to learn but update="
                               f"{self.update!r}; give update='none' with it")
        return self


def default_cache_dir() -> Path:
    """Where internal models are cached: $XDG_CACHE_HOME/imitate/internal-models."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "imitate" / "internal-models"
