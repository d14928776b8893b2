"""Random valid scenes from (task, seed, number of objects)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from world.errors import SceneError
from world.spec import (
    COLOURS,
    MAX_OBJECTS,
    ArenaSpec,
    BinSpec,
    CameraConfig,
    HandSpec,
    ObjectSpec,
    PusherSpec,
    SceneSpec,
)
from world.tasks import Task, task_named

PIT_MARGIN_M = 0.12
GAP_M = 0.05
MAX_TRIES = 2000  # layouts drawn from the seed's stream before giving up (crowded sorts need ~600)
BIN_DEPTH_M = 0.6
DEEP_BIN_DEPTH_M = 0.75  # for four items or more: a pit that holds them all without overflowing


@dataclass(frozen=True)
class LayoutSettings:
    """What the generator draws layouts from, beyond (task, seed, items); the defaults give the
    standard layouts. `bins_at_walls` puts the bins as far out as the floor allows;
    `pusher_fraction` parks the pusher at that fraction of the arena's width, with
    `items_within_m` the items drawn within that distance of it, half on each side, or
    `items_at_m` item k at that offset from it (only the items' sizes, colours, masses and
    surfaces drawn)."""

    arena_width_m: float = 4.0
    n_bins: int | None = None  # None: by task
    bins_at_walls: bool = False
    size_m: tuple[float, float] | None = None  # item sizes; None: by how crowded
    pusher_fraction: float | None = None
    items_within_m: float | None = None
    items_at_m: tuple[float, ...] | None = None
    shape: str | None = None  # every item's shape; None: drawn


STANDARD_LAYOUT = LayoutSettings()


def generate_scene(
    task: str, seed: int, n_objects: int = 3, for_pusher: bool = False,
    settings: LayoutSettings = STANDARD_LAYOUT,
) -> SceneSpec:
    """A random layout by the task's rule: bins, items resting on the floor, the pusher parked
    clear of them (for more than six items there is no room to park it: such scenes are for
    the hand).

    `for_pusher` keeps only layouts the pusher's body can solve, as the task judges them
    (`Task.pusher_blocker`), drawing again until one is; nothing is changed to make a layout
    solvable. If no draw is, the error says why the last one was not."""
    if settings.items_at_m is not None and len(settings.items_at_m) != n_objects:
        raise SceneError(f"n_objects={n_objects} but the layout places {len(settings.items_at_m)} "
                         "items at fixed offsets; use that many")
    if for_pusher and n_objects > 6:
        raise SceneError(f"n_objects={n_objects} leaves no room for the pusher; use at most 6")
    rules = task_named(task)
    if not 1 <= n_objects <= MAX_OBJECTS:
        raise SceneError(f"n_objects={n_objects!r} is outside [1, {MAX_OBJECTS}]")
    if seed < 0:
        raise SceneError(f"seed={seed!r} must be a non-negative integer")
    rng = np.random.default_rng(seed)
    blocked = None
    for _ in range(MAX_TRIES):
        spec = _try_layout(rules, n_objects, rng, settings)
        if spec is not None and not rules.keeps(spec):
            spec = None
        if spec is not None and for_pusher:
            blocked = rules.pusher_blocker(spec) or blocked
            spec = rules.for_pusher(spec)
        if spec is not None:
            return spec.validate()
    if blocked is not None:
        raise SceneError(
            f"none of {MAX_TRIES} {task} layouts of {n_objects} items drawn from seed {seed} is "
            f"one the pusher's body can solve (the last: {blocked}); use fewer objects")
    raise SceneError(f"could not place {n_objects} objects for task {task!r} with seed {seed}")


def _try_layout(
    task: Task, n: int, rng: np.random.Generator, settings: LayoutSettings
) -> SceneSpec | None:
    arena = ArenaSpec(width_m=settings.arena_width_m)
    crowded = n > 6
    if settings.n_bins is not None:
        n_bins = settings.n_bins
    else:
        # Drawn for every task, whether its rule uses it or not, so that a seed's layouts of
        # every task stay the same when the rules change.
        drawn = 1 if crowded else int(rng.integers(1, 3))
        n_bins = task.bin_count(n, crowded, drawn)
    bin_colours = tuple(str(c) for c in rng.choice(COLOURS, size=n_bins, replace=False))
    width = float(rng.uniform(0.30, 0.36))
    lo, hi = arena.inner_left_m + 0.45, arena.inner_right_m - 0.45
    xs = np.linspace(lo, hi, n_bins) if settings.bins_at_walls else np.sort(
        rng.uniform(lo, hi, size=n_bins))
    if n_bins > 1 and np.diff(xs).min() < 0.9:
        return None
    depth = BIN_DEPTH_M if n <= 3 else DEEP_BIN_DEPTH_M
    bins = tuple(
        BinSpec(f"bin_{c}", c, round(float(x), 3), width, depth)
        for c, x in zip(bin_colours, xs, strict=True)
    )
    size_lo, size_hi = settings.size_m or (
        (0.10, 0.13) if crowded else (0.12, 0.20 if n <= 4 else 0.15))
    taken = [(b.left_m - PIT_MARGIN_M, b.right_m + PIT_MARGIN_M) for b in bins]
    pusher = PusherSpec()
    px = float(rng.uniform(arena.inner_left_m + 0.41, arena.inner_right_m - 0.41)
               if settings.pusher_fraction is None else settings.pusher_fraction * arena.width_m)
    if not crowded:  # in crowded scenes the cart may start over items: a scene for the hand only
        taken.append((px - pusher.width_m / 2 - GAP_M, px + pusher.width_m / 2 + GAP_M))
    objects = []
    for k in range(n):
        shape = settings.shape or str(rng.choice(("ball", "block")))
        colour = str(rng.choice(task.item_colours(bin_colours)))
        size = float(rng.uniform(size_lo, size_hi))
        half = size / 2 * (1.0 if shape == "ball" else np.sqrt(2))
        x_lo, x_hi = arena.inner_left_m + half + 0.02, arena.inner_right_m - half - 0.02
        if settings.items_within_m is not None:  # half the items on each side of the pusher
            x_lo, x_hi = (max(x_lo, px - settings.items_within_m), px) if k % 2 == 0 else (
                px, min(x_hi, px + settings.items_within_m))
        if settings.items_at_m is not None:
            x = px + settings.items_at_m[k]
            if not _clear(x, half, taken):
                return None
        else:
            for _ in range(100):
                x = float(rng.uniform(x_lo, x_hi))
                if _clear(x, half, taken):
                    break
            else:
                return None
        taken.append((x - half, x + half))
        objects.append(
            ObjectSpec(
                name=f"{shape}_{k}",
                shape=shape,
                colour=colour,
                x_m=round(x, 4),
                y_m=round(arena.floor_y_m + size / 2 + 0.0005, 4),
                size_m=round(size, 4),
                mass_kg=round(float(rng.uniform(0.2, 0.5)), 3),
                friction=round(float(rng.uniform(0.5, 0.9)), 3),
                elasticity=round(float(rng.uniform(0.55, 0.75)), 3),
                angle_rad=round(float(rng.uniform(-np.pi, np.pi)), 4) if shape == "ball" else 0.0,
            )
        )
    hand = HandSpec(
        x_m=round(float(rng.uniform(0.4, arena.width_m - 0.4)), 3),
        y_m=round(float(rng.uniform(1.7, 2.2)), 3),
    )
    camera = CameraConfig()
    return SceneSpec(
        task=task.name,
        bins=bins,
        objects=tuple(objects),
        arena=arena,
        pusher=PusherSpec(x_m=round(px, 3)),
        hand=hand,
        camera=CameraConfig(  # square pixels: the image as wide as the arena, per metre
            width_px=round(camera.width_px * arena.width_m / ArenaSpec().width_m)),
    )


def _clear(x_m: float, half_m: float, taken: list[tuple[float, float]]) -> bool:
    """Whether an item of that half-width at x keeps GAP_M from every taken interval."""
    return all(x_m + half_m + GAP_M < a or x_m - half_m - GAP_M > b for a, b in taken)
