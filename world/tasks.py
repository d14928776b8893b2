"""The tasks, one registry entry each: everything that differs between them lives here.

A task gives the scene generator its layout rule (how many bins, which colours items take,
which layouts are worth demonstrating), the hand its script, each item its goal, the rule for
when an item is at its goal, the reward, the scene rules it adds to `SceneSpec.validate`, and
the layouts the pusher's body can solve. Success and reward are judged from items' x and bin
index alone, so the physics' ground truth and the pusher's internal states (a place is a floor
location or a bin) are judged by the same functions. The reward is minus the items' summed
distance to their goal, 0 when every item is there: for the bin tasks the Euclidean distance
from the item (resting on the floor, or at the bottom of a bin that is not its goal) to its
nearest goal bin's opening, as the thesis's reward (ch. 7); for `clear-left` the horizontal
distance to the middle. Nothing outside this module branches on a task's name: adding a task is
one entry in `TASK_LIST` (and its tests).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from world.errors import SceneError
from world.hand import cruise, drop_over, home, pick_up, set_down, step_back, throw_into
from world.physics import Physics
from world.spec import COLOURS, SceneSpec

SET_DOWN_CLEARANCE_M = 0.05  # between an item set down and its neighbours or a pit's edge
SET_DOWN_SPREAD_M = 0.3


def first_pit_ahead(spec: SceneSpec, x_m: float) -> int | None:
    """Index of the first bin an item at `x_m` falls into when pushed away from the cart
    (the cart cannot pass items, so it can only push them away from itself)."""
    side = -1.0 if x_m < spec.pusher.x_m else 1.0
    ahead = [(abs(b.x_m - x_m), k) for k, b in enumerate(spec.bins) if (b.x_m - x_m) * side > 0]
    return min(ahead)[1] if ahead else None


def place_x_m(spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
    """Where each item counts as being: its bin's centre when it is in one, else its x."""
    bins_x = np.array([b.x_m for b in spec.bins])
    bin_index = np.asarray(bin_index)
    return np.where(bin_index >= 0, bins_x[np.maximum(bin_index, 0)], x_m)


@dataclass(frozen=True)
class Task(ABC):
    """One task. Arrays of items' x and bin index have the items on their last axis and any
    leading shape (one frame, or every state of an internal model)."""

    name: str
    goal: str  # what counts as done, one line (help texts, docs)

    @abstractmethod
    def bin_count(self, n_objects: int, crowded: bool, drawn: int) -> int:
        """How many bins a generated layout of `n_objects` items has; `drawn` is the
        generator's random draw of one or two (one in crowded layouts), for a task that wants
        it."""

    @abstractmethod
    def item_colours(self, bin_colours: tuple[str, ...]) -> tuple[str, ...]:
        """The colours the generator draws items' colours from, given the bins'."""

    def keeps(self, spec: SceneSpec) -> bool:
        """Whether a generated layout is one to demonstrate (else the generator draws again)."""
        return True

    @abstractmethod
    def validate(self, spec: SceneSpec) -> None:
        """The scene rules this task adds to `SceneSpec.validate`; raises SceneError."""

    @abstractmethod
    def done(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        """Per item, whether it is at its goal (x in metres, bin index -1 on the floor)."""

    @abstractmethod
    def distance_m(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        """Per item, its distance to its goal; 0 where it is at its goal."""

    @abstractmethod
    def goal_x_m(self, spec: SceneSpec, x_m: np.ndarray) -> np.ndarray:
        """Per item on the floor at `x_m`, the nearest x where its goal is."""

    @abstractmethod
    def script(self, physics: Physics, rng: np.random.Generator,
               order: Sequence[int] | None = None,
               bins: Sequence[int] | None = None) -> Iterator[None]:
        """The hand performs the task (a script for `world.episode.run_episode`), taking the
        items in `order` (spec indices) or, if None, in an order drawn from `rng`; `bins`
        (per item, a bin index or -1) fixes the bin each item goes into where the task lets
        the hand choose one (else it is drawn)."""

    @abstractmethod
    def pusher_blocker(self, spec: SceneSpec) -> str | None:
        """Why the pusher's body cannot solve this layout, in one line (None if it may: the
        pusher's own explored model has the last word)."""

    def for_pusher(self, spec: SceneSpec) -> SceneSpec | None:
        """The layout if the pusher's body can solve it (`pusher_blocker`), else None; never
        changed to make it so."""
        return spec if self.pusher_blocker(spec) is None else None

    def success(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        """Every item at its goal."""
        return self.done(spec, x_m, bin_index).all(axis=-1)

    def reward(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> float:
        """Minus the items' summed distance to their goals; 0 when every item is at its goal
        (one frame)."""
        total = 0.0
        for d in self.distance_m(spec, x_m, bin_index).tolist():
            total += d
        return -total


BinRule = Callable[[int, bool, int], int]


def one_or_two_bins(n_objects: int, crowded: bool, drawn: int) -> int:
    """The generator's draw: one or two bins, one in crowded layouts."""
    return drawn


def one_bin(n_objects: int, crowded: bool, drawn: int) -> int:
    return 1


def bin_per_item(n_objects: int, crowded: bool, drawn: int) -> int:
    """One bin per item, two to three (two in crowded layouts)."""
    return 2 if crowded else min(3, max(2, n_objects))


@dataclass(frozen=True)
class BinTask(Task):
    """Every item into one of its goal bins: any bin, or with `by_colour` the bin of its colour
    (an object's `target_bin` overrides both). The hand drops each item into a goal bin, or
    with `throws` throws it in from beside the bin."""

    bins: BinRule = one_or_two_bins
    by_colour: bool = False
    throws: bool = False

    def bin_count(self, n_objects: int, crowded: bool, drawn: int) -> int:
        return self.bins(n_objects, crowded, drawn)

    def item_colours(self, bin_colours: tuple[str, ...]) -> tuple[str, ...]:
        return bin_colours if self.by_colour else COLOURS

    def goal_bins(self, spec: SceneSpec) -> list[tuple[int, ...]]:
        """For each object, the indices of the bins that count as its goal."""
        out = []
        for o in spec.objects:
            if o.target_bin is not None:
                out.append(tuple(k for k, b in enumerate(spec.bins) if b.name == o.target_bin))
            elif self.by_colour:
                out.append(tuple(k for k, b in enumerate(spec.bins) if b.colour == o.colour))
            else:
                out.append(tuple(range(len(spec.bins))))
        return out

    def validate(self, spec: SceneSpec) -> None:
        if not self.by_colour:
            return
        bin_colours = {b.colour for b in spec.bins}
        for o in spec.objects:
            if o.colour not in bin_colours:
                raise SceneError(
                    f"task {self.name!r} needs a bin of colour {o.colour!r} for object "
                    f"{o.name!r}; bin colours are {sorted(bin_colours)}"
                )

    def done(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        bin_index = np.asarray(bin_index)
        out = np.zeros(bin_index.shape, dtype=bool)
        for i, goals in enumerate(self.goal_bins(spec)):
            # A comparison with each goal, not np.isin: its set machinery costs 25 us a call.
            out[..., i] = (bin_index[..., i, None] == np.array(goals, dtype=np.int64)).any(-1)
        return out

    def distance_m(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        """Euclidean, from the item's centre to its nearest goal bin's opening (the bin's
        centre at floor level). The item is at its own x, resting on the floor or, in a bin
        that is not its goal, on that bin's bottom: its height comes from its place, so the
        internal model's places and the physics are judged alike."""
        x_m = np.asarray(x_m, dtype=np.float64)
        bin_index = np.asarray(bin_index)
        floor = spec.arena.floor_y_m
        radius = np.array([o.radius_m for o in spec.objects])
        bottom = np.array([floor - b.depth_m for b in spec.bins])
        y = np.where(bin_index >= 0, bottom[np.maximum(bin_index, 0)], floor) + radius
        out = np.empty_like(x_m)
        for i, goals in enumerate(self.goal_bins(spec)):
            goal_x = np.array([spec.bins[k].x_m for k in goals])
            gap = np.hypot(x_m[..., i, None] - goal_x, (y[..., i] - floor)[..., None])
            out[..., i] = gap.min(axis=-1)
        return np.where(self.done(spec, x_m, bin_index), 0.0, out)

    def goal_x_m(self, spec: SceneSpec, x_m: np.ndarray) -> np.ndarray:
        x_m = np.asarray(x_m, dtype=np.float64)
        out = np.empty_like(x_m)
        for i, goals in enumerate(self.goal_bins(spec)):
            goal_x = np.array([spec.bins[k].x_m for k in goals])
            nearest = np.argmin(np.abs(x_m[..., i, None] - goal_x), axis=-1)
            out[..., i] = goal_x[nearest]
        return out

    def script(self, physics: Physics, rng: np.random.Generator,
               order: Sequence[int] | None = None,
               bins: Sequence[int] | None = None) -> Iterator[None]:
        """The items in `order` (default: a seeded random order): pick each up, carry it over
        one of its goal bins (`bins[i]` if that is one, else drawn) and drop it in, or throw it
        in."""
        spec = physics.spec
        goals = self.goal_bins(spec)
        cruise_y, speed = cruise(spec, rng)
        for i in rng.permutation(len(spec.objects)) if order is None else order:
            x = yield from pick_up(physics, int(i), cruise_y, speed, rng)
            chosen = bins[i] if bins is not None and bins[i] in goals[i] else None
            target = spec.bins[int(rng.choice(goals[i])) if chosen is None else chosen]
            if self.throws:
                yield from throw_into(physics, target.x_m, x, rng)
            else:
                yield from drop_over(physics, int(i), target.x_m, cruise_y, speed, rng)
            yield from step_back(physics, cruise_y, speed, rng)
        yield from home(physics, speed)

    def pusher_blocker(self, spec: SceneSpec) -> str | None:
        """Each item's goal must be the first pit ahead of it: the cart cannot pass items, so
        it pushes each away from itself, and an item drops into the first pit it reaches."""
        for o, g in zip(spec.objects, self.goal_bins(spec), strict=True):
            k = first_pit_ahead(spec, o.x_m)
            side = "left" if o.x_m < spec.pusher.x_m else "right"
            if k is None:
                return (f"{o.name} has no bin on its {side} (the cart, at x={spec.pusher.x_m:g} "
                        f"m, can only push it {side}, away from itself)")
            if k not in g:
                goal = " or ".join(spec.bins[j].name for j in g)
                return (f"{o.name}'s goal {goal} lies behind {spec.bins[k].name}: pushed {side} "
                        f"(away from the cart) it falls into {spec.bins[k].name} first")
        return None


@dataclass(frozen=True)
class ClearLeft(Task):
    """Every item ends right of the arena's middle (its centre at or past it), on the floor or
    in a bin whose centre is there. The hand carries each item from the left half across and
    sets it down on a free stretch of floor on the right (or, with no room, drops it into a
    bin there); items already on the right stay. The cart cannot pass items, so the pusher can
    only push them right from its left: a layout is the pusher's if the cart starts left of
    every item in the left half and no pit lies between such an item and the middle."""

    def middle_x_m(self, spec: SceneSpec) -> float:
        return spec.arena.width_m / 2

    def bin_count(self, n_objects: int, crowded: bool, drawn: int) -> int:
        return one_bin(n_objects, crowded, drawn)

    def item_colours(self, bin_colours: tuple[str, ...]) -> tuple[str, ...]:
        return COLOURS

    def keeps(self, spec: SceneSpec) -> bool:
        """Something to clear, and room for it: at least one item starts in the left half, and
        the right half has a bin, or floor where the hand can set every such item down even if
        each took `SET_DOWN_SPREAD_M` more than its size."""
        mid = self.middle_x_m(spec)
        left = [o for o in spec.objects if o.x_m < mid]
        if not left:
            return False
        if any(b.x_m >= mid for b in spec.bins):
            return True
        placed = [(o.x_m, o.bound_radius_m) for o in spec.objects if o.x_m >= mid]
        for o in left:
            r = o.bound_radius_m + SET_DOWN_SPREAD_M / 2
            free = self._spots(spec, r, placed)
            if not len(free):
                return False
            placed.append((float(free[0]), r))
        return True

    def validate(self, spec: SceneSpec) -> None:
        for o in spec.objects:
            if o.target_bin is not None:
                raise SceneError(
                    f"object {o.name!r} has target_bin={o.target_bin!r}, but task {self.name!r} "
                    "has no goal bins (its goal is the right half); remove target_bin"
                )

    def done(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        return place_x_m(spec, x_m, bin_index) >= self.middle_x_m(spec)

    def distance_m(self, spec: SceneSpec, x_m: np.ndarray, bin_index: np.ndarray) -> np.ndarray:
        """From where the item counts as being (`place_x_m`) to the middle."""
        return np.maximum(self.middle_x_m(spec) - place_x_m(spec, x_m, bin_index), 0.0)

    def goal_x_m(self, spec: SceneSpec, x_m: np.ndarray) -> np.ndarray:
        return np.maximum(np.asarray(x_m, dtype=np.float64), self.middle_x_m(spec))

    def script(self, physics: Physics, rng: np.random.Generator,
               order: Sequence[int] | None = None,
               bins: Sequence[int] | None = None) -> Iterator[None]:
        """The items in `order` (default: a seeded random order); each one not yet at its goal
        is picked up and carried across (to a free spot: `bins` does not apply)."""
        spec = physics.spec
        cruise_y, speed = cruise(spec, rng)
        for i in rng.permutation(len(spec.objects)) if order is None else order:
            xy = physics.xy_m
            if self.done(spec, xy[:, 0], physics.bin_index(xy))[i]:
                continue
            yield from pick_up(physics, int(i), cruise_y, speed, rng)
            spot = self._free_spot(physics, int(i), rng)
            if spot is not None:
                yield from set_down(physics, int(i), spot, cruise_y, speed)
            else:
                yield from drop_over(physics, int(i), self._goal_bin_x(spec), cruise_y, speed,
                                     rng)
            yield from step_back(physics, cruise_y, speed, rng)
        yield from home(physics, speed)

    def _free_spot(self, physics: Physics, i: int, rng: np.random.Generator) -> float | None:
        """A random x right of the middle where item i can rest on the floor clear of the other
        floor items and of the pits, within `SET_DOWN_SPREAD_M` of the first such x from the
        middle (items set down close together leave room for the rest), or None if there is
        no room."""
        spec = physics.spec
        on_floor = physics.bin_index(physics.xy_m) < 0
        others = [(float(physics.xy_m[k, 0]), o.bound_radius_m)
                  for k, o in enumerate(spec.objects) if k != i and on_floor[k]]
        free = self._spots(spec, spec.objects[i].bound_radius_m, others)
        if not len(free):
            return None
        return float(rng.choice(free[free <= free[0] + SET_DOWN_SPREAD_M]))

    def _spots(
        self, spec: SceneSpec, r_m: float, others: list[tuple[float, float]]
    ) -> np.ndarray:
        """Candidate centres (5 mm apart) right of the middle where an item of bound radius
        `r_m` rests on the floor clear of the pits and of `others` ((x, bound radius) each)."""
        c = SET_DOWN_CLEARANCE_M
        xs = np.arange(self.middle_x_m(spec) + r_m + c, spec.arena.inner_right_m - r_m - 0.02,
                       0.005)
        free = np.ones(len(xs), dtype=bool)
        for b in spec.bins:
            free &= (xs + r_m < b.left_m - c) | (xs - r_m > b.right_m + c)
        for x, r in others:
            free &= np.abs(xs - x) > r_m + r + c
        return xs[free]

    def _goal_bin_x(self, spec: SceneSpec) -> float:
        mid = self.middle_x_m(spec)
        right = [b.x_m for b in spec.bins if b.x_m >= mid]
        if not right:
            raise SceneError(
                f"task {self.name!r}: no room right of the middle for another item and no bin "
                "there; use fewer objects"
            )
        return min(right)

    def pusher_blocker(self, spec: SceneSpec) -> str | None:
        mid = self.middle_x_m(spec)
        for o in spec.objects:
            if o.x_m >= mid:
                continue
            if o.x_m < spec.pusher.x_m:
                return (f"{o.name} is left of the middle and of the cart: the cart can only "
                        "push it further left")
            k = first_pit_ahead(spec, o.x_m)
            if k is not None and spec.bins[k].x_m < mid:
                return (f"{o.name} falls into {spec.bins[k].name}, left of the middle, before "
                        "it gets there")
        return None


TASK_LIST: tuple[Task, ...] = (
    BinTask("clean", "every item in a bin"),
    BinTask("sort", "every item in the bin of its colour", bins=bin_per_item, by_colour=True),
    BinTask("throw", "every item thrown into the bin", bins=one_bin, throws=True),
    ClearLeft("clear-left", "every item right of the arena's middle (floor or bin)"),
)
TASKS: tuple[str, ...] = tuple(t.name for t in TASK_LIST)
_BY_NAME = {t.name: t for t in TASK_LIST}


def task_named(name: str) -> Task:
    """The registered task called `name`; a SceneError naming the valid ones otherwise."""
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise SceneError(f"task={name!r} is unknown; choose one of {', '.join(TASKS)}") from None
