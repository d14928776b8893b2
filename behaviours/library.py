"""Generic behaviour policies (thesis Fig. 6.4) and the library that keeps them on disk.

A generic policy is one Q table per behaviour type, trained over instances from several
layouts at once. Its state code is layout-independent, relative to a focus item:

    focus    the behaviour's item while it is on the floor, else the floor item nearest the cart;
    code 0   no item left on the floor;
    else     1 + (dc, db, target_in_bin, others, goal) in row-major order, with
             dc = cart location - focus location, clipped to [-3, 3],
             db = focus location - its nearest goal bin (in location spacings), rounded and
                  clipped to [-4, 4] (the sign says on which side of the bin it lies),
             target_in_bin = the behaviour's item lies in a bin,
             others = another item besides the focus is on the floor,
             goal = where the behaviour's item is to end, relative to where it is: there (or
                    beyond reach, in a bin), in a bin, or goal - place clipped to [-2, 2].
The goal makes the policy goal-conditioned: one behaviour label covers ends that move the item
and ends where only the cart moves, and without it the two share every code.
Its actions are relative too: drive to the focus location + d for d in (-2, -1, 1, 2) (clipped
to the floor), then the four pushes; STOP last. A library maps (behaviour label, item shape) to
such a policy; it is saved as one .npz (Q, visits, JSON metadata), written atomically.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from behaviours.sarsa import Instance, Problem, SarsaResult, greedy_action
from correspond.features import match_items
from correspond.internal_model import InternalModel
from correspond.search import Proposals
from observe.model import DemonstrationModel
from observe.segment import STATE_FEATURES
from world.episode import target_bins
from world.errors import ImitateError
from world.spec import SceneSpec
from world.vocabulary import Behaviour

MOVE_OFFSETS = (-2, -1, 1, 2)
N_PUSHES = 4
N_GENERIC_ACTIONS = len(MOVE_OFFSETS) + N_PUSHES
DC_MAX, DB_MAX, GOAL_MAX = 3, 4, 2
GOAL_THERE, GOAL_BIN = 0, 2 * GOAL_MAX + 1  # goal codes besides the offsets 1 .. 2 * GOAL_MAX
N_GOALS = GOAL_BIN + 1
N_CODES = 1 + (2 * DC_MAX + 1) * (2 * DB_MAX + 1) * 2 * 2 * N_GOALS
LIBRARY_FILE = "library.npz"
LIBRARY_VERSION = 2


@dataclass(frozen=True)
class GenericInstance:
    """A behaviour instance seen through the relative encoding of its layout."""

    instance: Instance
    codes: np.ndarray  # (S,) int, the code of every internal state
    actions: np.ndarray  # (S, N_GENERIC_ACTIONS) int, each generic action as a model action


def goal_code(place: int, goal: int, n_locations: int) -> int:
    """Where an item at `place` is to end (`goal`, a place), relative to it (module docstring)."""
    if place >= n_locations or place == goal:
        return GOAL_THERE
    if goal >= n_locations:
        return GOAL_BIN
    offset = int(np.clip(goal - place, -GOAL_MAX, GOAL_MAX))
    return offset + GOAL_MAX + (offset < 0)


def relative_encoding(
    spec: SceneSpec, model: InternalModel, item: int, goal: int
) -> tuple[np.ndarray, np.ndarray]:
    """(codes (S,), actions (S, N_GENERIC_ACTIONS)) for a behaviour that takes `item` (spec
    order) to the place `goal`."""
    n_loc = model.n_locations
    spacing = float(model.locations_x_m[1] - model.locations_x_m[0])
    bin_loc = (model.bin_x_m - model.locations_x_m[0]) / spacing
    goals = target_bins(spec)
    states = model.states.astype(np.int64)
    codes = np.zeros(len(states), dtype=np.int64)
    actions = np.empty((len(states), N_GENERIC_ACTIONS), dtype=np.int64)
    pushes = n_loc + np.arange(N_PUSHES)
    for s, (cart, *places) in enumerate(states.tolist()):
        floor = [i for i, p in enumerate(places) if p < n_loc]
        if item in floor:
            focus = item
        elif floor:
            focus = min(floor, key=lambda i: (abs(places[i] - cart), i))
        else:
            focus = -1
        anchor = places[focus] if focus >= 0 else cart
        moves = np.clip(anchor + np.array(MOVE_OFFSETS), 0, n_loc - 1)
        actions[s] = np.concatenate([moves, pushes])
        if focus < 0:
            continue
        dc = int(np.clip(cart - places[focus], -DC_MAX, DC_MAX))
        offsets = [places[focus] - bin_loc[g] for g in goals[focus]]
        db = int(np.clip(np.round(min(offsets, key=abs)), -DB_MAX, DB_MAX))
        in_bin = int(places[item] >= n_loc)
        others = int(len(floor) > 1)
        cell = (dc + DC_MAX) * (2 * DB_MAX + 1) + (db + DB_MAX)
        codes[s] = 1 + ((cell * 2 + in_bin) * 2 + others) * N_GOALS + goal_code(
            places[item], goal, n_loc)
    return codes, actions


def generic_problem(instances: list[GenericInstance]) -> Problem:
    """One Problem over instances from many layouts, with Q over the relative codes."""
    return Problem(
        instances=tuple(g.instance for g in instances),
        n_codes=N_CODES,
        n_actions=N_GENERIC_ACTIONS,
        encode=lambda i, s: int(instances[i].codes[s]),
        to_action=lambda i, s, a: int(instances[i].actions[s, a]),
    )


def observed_goal(model: InternalModel, observed: DemonstrationModel, track: int, j: int) -> int:
    """The place a track holds at the end of its behaviour from slice j (slice j + 1, or j at
    the last slice): the bin nearest its x if it is seen in one, else the floor location."""
    held = observed.features[min(j + 1, observed.n_slices - 1), track]
    x_m = np.nan_to_num(held[STATE_FEATURES.index("x_m")])
    if held[STATE_FEATURES.index("bin")] >= 0:
        return model.n_locations + int(np.argmin(np.abs(model.bin_x_m - x_m)))
    return int(np.argmin(np.abs(model.locations_x_m - x_m)))


def library_proposals(library: Library, spec: SceneSpec, model: InternalModel,
                      observed: DemonstrationModel) -> Proposals:
    """The library as correspond's search guide (`correspond.search.astar`): at node (s, j), for
    every item whose observed behaviour at slice j has a policy for its shape, that policy's
    greedy action in s (none if it would STOP), with the goal the item is seen to reach
    (`observed_goal`). None (no guidance) where no item's behaviour is in the library, or where
    a policy never met s's code in training."""
    track_of = match_items(spec, observed)
    per_slice: list[list[tuple[LibraryEntry, np.ndarray, np.ndarray]]] = []
    tables: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    for j in range(observed.n_slices):
        known = []
        for item, track in enumerate(track_of):
            code = int(observed.behaviour[j, track])
            shape = spec.objects[item].shape
            entry = library.get(Behaviour(code).name, shape) if code >= 0 else None
            if entry is not None:
                key = (item, observed_goal(model, observed, int(track), j))
                if key not in tables:
                    tables[key] = relative_encoding(spec, model, *key)
                known.append((entry, *tables[key]))
        per_slice.append(known)
    memo: dict[tuple[int, int], list[int] | None] = {}

    def proposals(s: int, j: int) -> list[int] | None:
        if (s, j) not in memo:
            if not per_slice[j]:
                memo[s, j] = None
            else:
                chosen: list[int] | None = []
                for entry, codes, actions in per_slice[j]:
                    x = int(codes[s])
                    if not entry.visits[x].any():
                        chosen = None
                        break
                    a = greedy_action(entry.q[x], entry.visits[x])
                    if a < N_GENERIC_ACTIONS:
                        chosen.append(int(actions[s, a]))
                memo[s, j] = chosen
        return memo[s, j]

    return proposals


@dataclass(frozen=True)
class LibraryEntry:
    label: str  # behaviour label (world.vocabulary.Behaviour name)
    shape: str  # item shape, the object class the policy is for
    q: np.ndarray  # (N_CODES, N_GENERIC_ACTIONS + 1)
    visits: np.ndarray  # (N_CODES, N_GENERIC_ACTIONS + 1) int
    n_instances: int
    layouts: tuple[int, ...]  # seeds of the layouts it was trained on

    @property
    def key(self) -> tuple[str, str]:
        return (self.label, self.shape)

    def as_result(self) -> SarsaResult:
        empty = np.zeros(0)
        return SarsaResult(self.q, self.visits, empty, empty)


@dataclass(frozen=True)
class Library:
    entries: tuple[LibraryEntry, ...]

    def get(self, label: str, shape: str) -> LibraryEntry | None:
        return next((e for e in self.entries if e.key == (label, shape)), None)

    def as_markdown(self) -> str:
        lines = ["| behaviour | shape | instances | layouts | codes visited |",
                 "| --- | --- | --- | --- | --- |"]
        for e in self.entries:
            seen = int(e.visits.any(axis=1).sum())
            layouts = ", ".join(str(s) for s in e.layouts)
            lines.append(
                f"| {e.label} | {e.shape} | {e.n_instances} | {layouts} | {seen}/{N_CODES} |"
            )
        return "\n".join(lines)


def save_library(library: Library, directory: Path) -> Path:
    """Write DIR/library.npz atomically (temp file in DIR, then os.replace)."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ImitateError(f"library path {str(directory)!r} is a file; give a directory")
    directory.mkdir(parents=True, exist_ok=True)
    meta = {
        "version": LIBRARY_VERSION,
        "n_codes": N_CODES,
        "n_actions": N_GENERIC_ACTIONS,
        "entries": [
            {"label": e.label, "shape": e.shape, "n_instances": e.n_instances,
             "layouts": list(e.layouts)}
            for e in library.entries
        ],
    }
    arrays = {"meta": np.array(json.dumps(meta, sort_keys=True))}
    for k, e in enumerate(library.entries):
        arrays[f"q_{k}"] = e.q
        arrays[f"visits_{k}"] = e.visits
    path = directory / LIBRARY_FILE
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".library-", suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def load_library(directory: Path) -> Library:
    """Read DIR/library.npz; a missing or damaged file is an ImitateError naming it."""
    path = Path(directory) / LIBRARY_FILE
    if not path.is_file():
        raise ImitateError(
            f"no behaviour library at {str(path)!r}; build one with `imitate behaviours "
            f"--library {directory}` first"
        )
    fix = "delete it and build the library again with `imitate behaviours`"
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("version") != LIBRARY_VERSION:
                raise ImitateError(
                    f"behaviour library {str(path)!r} has version {meta.get('version')!r}, "
                    f"expected {LIBRARY_VERSION}; {fix}"
                )
            shape = (N_CODES, N_GENERIC_ACTIONS + 1)
            entries = []
            for k, m in enumerate(meta["entries"]):
                q, visits = data[f"q_{k}"], data[f"visits_{k}"]
                if q.shape != shape or visits.shape != shape:
                    raise ImitateError(
                        f"behaviour library {str(path)!r} entry {k} has Q of shape {q.shape}, "
                        f"expected {shape}; {fix}"
                    )
                entries.append(LibraryEntry(str(m["label"]), str(m["shape"]), q, visits,
                                            int(m["n_instances"]), tuple(m["layouts"])))
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, EOFError) as exc:
        if isinstance(exc, ImitateError):
            raise
        raise ImitateError(f"behaviour library {str(path)!r} is damaged ({exc}); {fix}") from None
    return Library(tuple(entries))
