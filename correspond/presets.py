"""Layout families for the pusher: generator settings plus the internal model's grid.

`thesis` is the thesis's scale, aiming at 13,000+ reachable states for every seed. The pusher
cannot pass an item on the floor, and a block moves only while the cart pushes it (it stops
within millimetres of where the cart does): the blocks on one side form a chain whose
configurations follow from where its innermost block lies, so a side has about as many
configurations as locations between the cart and its pit, whatever its items. What multiplies
is independence: the configurations left of the cart times those right of it times where the
cart stands between them, about the cube of a side's length in locations. So the family parks
the cart in the middle of a 10.5 m arena with the bins at the walls, puts two blocks on each
side at fixed offsets from it (0.8 and 1.1 m) and uses 60 locations (the most the config
allows), every side about 25 locations long; a seed draws only the blocks' colours, sizes,
masses and surfaces, which move the grid and the pits' edges by a few centimetres, so the
count varies little from seed to seed (seeds 0-9: 18,600-18,604 states, `docs/results.md`).
Items drawn anywhere within 2 m of the cart, balls among them (a ball rolls on after a push,
as far as its draw lets it), gave seed 0 11,797 states on 52 locations and 36,892 on 56, and
seed 1's build had not finished at 2.4 times seed 0's work. Its learning leads A* by
the layer-minimum heuristic: with h = 0 an untrained D settles nearly every node of so large
a model.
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
