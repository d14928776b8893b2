"""Scripted expert demonstrations: the hand performs the scene's task (`world.tasks`).

The hand takes the items in a seeded random order, at seeded cruise heights and speeds; how it
moves each item to its goal is the task's script, made of the hand's skills (`world.hand`).
Repeated demonstrations of one layout (`repeated_demonstrations`) keep the first one's item
order and the bin each item went into, and draw everything else (cruise height and speed,
pauses, release points, camera noise) from their own seeds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from functools import partial

import numpy as np

from world.episode import Episode, EpisodeStream, collect
from world.hand import time_limit_s
from world.physics import Physics
from world.spec import SceneSpec
from world.tasks import task_named

REPEAT_SEED_OFFSET = 1_000_000  # repeat r of seed s's layout is demonstrated with s + r * this


def demonstration_script(physics: Physics, rng: np.random.Generator,
                         order: Sequence[int] | None = None,
                         bins: Sequence[int] | None = None) -> Iterator[None]:
    """The script of the task of the scene in `physics` (items in `order` and into `bins`,
    else drawn: `world.tasks.Task.script`)."""
    return task_named(physics.spec.task).script(physics, rng, order, bins)


def _script(order: Sequence[int] | None, bins: Sequence[int] | None):
    return partial(demonstration_script, order=None if order is None else tuple(order),
                   bins=None if bins is None else tuple(bins))


def run_demonstration(
    spec: SceneSpec, seed: int, progress: Callable[[int], None] | None = None,
    on_render: Callable[[np.ndarray, np.ndarray], None] | None = None,
    order: Sequence[int] | None = None, bins: Sequence[int] | None = None,
) -> Episode:
    """The scripted expert performs `spec.task` within `time_limit_s`; frames, truth and
    success come back (`Episode.failure` says why it failed; `on_render` as in
    `world.episode.run_episode`). `order` and `bins` fix the order the hand takes the items
    in and the bin each goes into."""
    return collect(demonstration_stream(spec, seed, order, bins, on_render), progress)


def demonstration_stream(spec: SceneSpec, seed: int, order: Sequence[int] | None = None,
                         bins: Sequence[int] | None = None,
                         on_render: Callable[[np.ndarray, np.ndarray], None] | None = None
                         ) -> EpisodeStream:
    """`run_demonstration` as a stream of frames, for a caller that perceives each frame as it
    is drawn and keeps none (a wide arena's episode is over a gigabyte of frames)."""
    return EpisodeStream(spec, "hand", _script(order, bins), seed,
                         max_duration_s=time_limit_s(spec), on_render=on_render)


def repeated_streams(spec: SceneSpec, seed: int, repeats: int) -> Iterator[EpisodeStream]:
    """`repeated_demonstrations` as streams: run each to its end before asking for the next
    (the repeats follow the first's item order and bins)."""
    _check_repeats(repeats)
    first = demonstration_stream(spec, seed)
    yield first
    yield from _follow_ups(spec, seed, repeats, first.outcome())


def _check_repeats(repeats: int) -> None:
    if repeats < 1:
        raise ValueError(f"repeats={repeats!r} must be at least 1; give 1 for one demonstration")


def _follow_ups(spec: SceneSpec, seed: int, repeats: int, first: Episode
                ) -> Iterator[EpisodeStream]:
    """Repeats 1 to `repeats` - 1: their own seeds, the first's item order and bins."""
    order, bins = grasp_order(first), end_bins(first)
    for r in range(1, repeats):
        yield demonstration_stream(spec, repeat_seed(seed, r), order, bins)


def grasp_order(episode: Episode) -> tuple[int, ...]:
    """The items in the order the hand first grasped them (never grasped ones last)."""
    grasped = episode.truth.grasped
    first = np.where(grasped.any(axis=0), grasped.argmax(axis=0), grasped.shape[0])
    return tuple(int(i) for i in np.argsort(first, kind="stable"))


def end_bins(episode: Episode) -> tuple[int, ...]:
    """The bin each item ended in (-1: on the floor)."""
    return tuple(int(b) for b in episode.truth.bin_index[-1])


def repeat_seed(seed: int, repeat: int) -> int:
    """The demonstrator's seed for repeat `repeat` (0 is the layout's own demonstration)."""
    return seed + repeat * REPEAT_SEED_OFFSET


def repeated_demonstrations(spec: SceneSpec, seed: int, repeats: int,
                            first: Episode | None = None) -> Iterator[Episode]:
    """`repeats` demonstrations of one layout, one at a time (each episode's frames are large:
    perceive one and drop it before the next): the first with `seed` (or `first`, if it was
    already run), the others with `repeat_seed`, the first's item order and its items' bins."""
    _check_repeats(repeats)
    if first is None:
        first = run_demonstration(spec, seed)
    yield first
    yield from (collect(stream) for stream in _follow_ups(spec, seed, repeats, first))
