"""Layout families for the pusher: generator settings plus the internal model's grid.

`thesis` is the thesis's scale, internal models of 13,000+ reachable states. The pusher cannot
pass an item on the floor, so items only ever move away from it and the items on one side form
a chain that advances one item at a time: a side's configurations grow with its length in
locations, not with its items' combinations, and more items on one side do not multiply the
space. What multiplies is independence: the configurations left of the cart times those right
of it times where the cart stands between them. So the family parks the cart in the middle of
a wide arena with the bins at the walls, puts half the items on each side near it (long runs
to the pits), and uses a dense grid of small items (every side about 23 locations long). The
count is steep in the grid: seed 0 has 11,797 states with 52 locations and 36,892 with 56
(`docs/results.md` has the per-seed table). Its learning leads A* by the layer-minimum
heuristic: with h = 0 an untrained D settles nearly every node of so large a model.
"""

from __future__ import annotations

from dataclasses import dataclass

from correspond.config import InternalModelConfig
from world.errors import ImitateError
from world.generate import STANDARD_LAYOUT, LayoutSettings, generate_scene
from world.spec import SceneSpec

DEFAULT_OBJECTS = 2
DEFAULT_LOCATIONS = 10


@dataclass(frozen=True)
class Preset:
    name: str
    n_objects: int
    n_locations: int
    settings: LayoutSettings
    max_states: int = InternalModelConfig.max_states
    layer_heuristic: bool = False  # learning's A* led by the layer-minimum heuristic


PRESETS = {
    "thesis": Preset(
        name="thesis",
        n_objects=4,
        n_locations=60,
        settings=LayoutSettings(arena_width_m=10.5, n_bins=2, bins_at_walls=True,
                                size_m=(0.09, 0.11), pusher_fraction=0.5,
                                items_at_m=(-0.8, 0.8, -1.1, 1.1), shape="block"),
        max_states=100_000,
        layer_heuristic=True,
    ),
}


def preset_named(name: str) -> Preset:
    if name not in PRESETS:
        raise ImitateError(f"preset {name!r} is unknown; choose one of {sorted(PRESETS)}")
    return PRESETS[name]


def layout_family(
    preset: str | None, n_objects: int | None, n_locations: int | None, trials: int = 1
) -> tuple[int, InternalModelConfig, LayoutSettings]:
    """(items, internal-model config, generator settings) of a preset, or of the standard
    pusher layouts with the given values (defaults where None); a preset refuses values of its
    own."""
    if preset is None:
        config = InternalModelConfig(n_locations=n_locations or DEFAULT_LOCATIONS, trials=trials)
        return n_objects or DEFAULT_OBJECTS, config.validate(), STANDARD_LAYOUT
    p = preset_named(preset)
    if n_objects is not None or n_locations is not None:
        raise ImitateError(
            f"preset {preset!r} sets the items ({p.n_objects}) and locations "
            f"({p.n_locations}); leave out --objects and --locations"
        )
    config = InternalModelConfig(n_locations=p.n_locations, trials=trials,
                                 max_states=p.max_states)
    return p.n_objects, config.validate(), p.settings


def layout_of(
    task: str, seed: int, preset: str | None, n_objects: int | None, n_locations: int | None
) -> tuple[SceneSpec, InternalModelConfig]:
    """The pusher's scene for (task, seed) in that family, and its internal-model config."""
    n_objects, config, settings = layout_family(preset, n_objects, n_locations)
    return generate_scene(task, seed, n_objects, for_pusher=True, settings=settings), config
