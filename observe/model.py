"""The demonstration model by time slicing (thesis ch. 4, Table 4.1).

Every object's event-driven fluent is a list of states at its change times. The model's slices
are the union of all objects' change times; at each slice every object has a state, and an
object with no change at a slice keeps its previous state (the thesis: "Object 1 has no state
transition at time 6.7 so it is treated as the same state at time 5.2").
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from observe.dtw import dtw
from observe.segment import STATE_FEATURES, Segments
from world.errors import ImitateError
from world.vocabulary import Behaviour


@dataclass(frozen=True)
class DemonstrationModel:
    """S slices of K objects. `state_index[s, k]` indexes object k's own state list (held over
    from its last change at or before slice s); `state_names` are those states' names, as in
    Table 4.1. `features` (S, K, F) are the held states' `STATE_FEATURES`; `behaviour` (S, K)
    the `Behaviour` code each object leaves its state with (its last one at the final slice).
    """

    object_names: tuple[str, ...]
    slice_times_s: np.ndarray  # (S,)
    slice_frames: np.ndarray  # (S,) int, -1 when the model was built from times alone
    state_index: np.ndarray  # (S, K) int
    state_names: tuple[tuple[str, ...], ...]  # (S, K)
    features: np.ndarray  # (S, K, F)
    behaviour: np.ndarray  # (S, K) int8, -1 when unknown
    agent_xy_m: np.ndarray  # (S, 2)

    @property
    def n_slices(self) -> int:
        return len(self.slice_times_s)

    def as_table(self, decimals: int = 1) -> list[list[str]]:
        """Rows in the style of Table 4.1: a header of slice times, then one row per object."""
        header = ["Objects"] + [f"Time ({t:.{decimals}f})" for t in self.slice_times_s]
        rows = [header]
        for k, name in enumerate(self.object_names):
            rows.append([name] + [self.state_names[s][k] for s in range(self.n_slices)])
        return rows

    def as_markdown(self, decimals: int = 1) -> str:
        rows = self.as_table(decimals)
        lines = ["| " + " | ".join(rows[0]) + " |", "|" + " --- |" * len(rows[0])]
        lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
        return "\n".join(lines)

    def slice_vectors(self) -> np.ndarray:
        """(S, 2K) object positions per slice, the sequence that DTW aligns."""
        xy = self.features[:, :, :2]
        return xy.reshape(self.n_slices, -1)


def time_slice(
    object_names: Sequence[str],
    change_times_s: Sequence[Sequence[float]],
    state_names: Sequence[Sequence[str]],
) -> tuple[np.ndarray, np.ndarray]:
    """Slice times (S,) = the union of every object's change times, and (S, K) the index of
    the state each object holds at each slice (its last change at or before the slice; before
    its first change, its first state)."""
    if not (len(object_names) == len(change_times_s) == len(state_names)):
        raise ImitateError(
            f"{len(object_names)} objects but {len(change_times_s)} change-time lists and "
            f"{len(state_names)} state-name lists; give one of each per object"
        )
    for name, times, names in zip(object_names, change_times_s, state_names, strict=True):
        t = np.asarray(times, dtype=np.float64)
        if len(t) == 0 or len(t) != len(names):
            raise ImitateError(
                f"object {name!r} has {len(t)} change times and {len(names)} states; each "
                "state needs its change time and an object needs at least one state"
            )
        if np.any(np.diff(t) < 0):
            raise ImitateError(f"object {name!r} change times {list(t)} must not decrease")
    slices = np.unique(np.concatenate([np.asarray(t, dtype=np.float64) for t in change_times_s]))
    index = np.stack(
        [
            np.maximum(np.searchsorted(np.asarray(t, np.float64), slices, side="right") - 1, 0)
            for t in change_times_s
        ],
        axis=1,
    )
    return slices, index


def model_from_events(
    object_names: Sequence[str],
    change_times_s: Sequence[Sequence[float]],
    state_names: Sequence[Sequence[str]],
) -> DemonstrationModel:
    """A model from change times and state names alone (no features), e.g. Table 4.1."""
    slices, index = time_slice(object_names, change_times_s, state_names)
    names = tuple(
        tuple(state_names[k][index[s, k]] for k in range(len(object_names)))
        for s in range(len(slices))
    )
    s_n, k_n = index.shape
    return DemonstrationModel(
        object_names=tuple(object_names),
        slice_times_s=slices,
        slice_frames=np.full(s_n, -1, dtype=np.int64),
        state_index=index,
        state_names=names,
        features=np.full((s_n, k_n, len(STATE_FEATURES)), np.nan),
        behaviour=np.full((s_n, k_n), -1, dtype=np.int8),
        agent_xy_m=np.full((s_n, 2), np.nan),
    )


def track_name(colour: str, shape: str, track_id: int) -> str:
    return f"{colour}_{shape}_{track_id}"


def demonstration_model(segments: Segments) -> DemonstrationModel:
    """Behaviour segments -> the time-sliced demonstration model, with the agent per slice."""
    k_n = len(segments.track_ids)
    if k_n == 0:
        raise ImitateError("no tracks to model; the demonstration shows no objects")
    dt = segments.frame_period_s
    names = tuple(
        track_name(c, s, t)
        for c, s, t in zip(segments.colour, segments.shape, segments.track_ids, strict=True)
    )
    frames = [np.asarray(f, dtype=np.int64) for f in segments.state_frames]
    state_names = [[f"S{i + 1}" for i in range(len(f))] for f in frames]
    slices_f, index = time_slice(names, frames, state_names)
    slices_f = slices_f.astype(np.int64)
    s_n = len(slices_f)
    features = np.stack(
        [segments.states[k][index[:, k]] for k in range(k_n)], axis=1
    )
    behaviour = np.stack(
        [segments.labels[slices_f, k] for k in range(k_n)], axis=1
    ).astype(np.int8)
    agent = segments.agent_xy_m[slices_f] if len(segments.agent_xy_m) else np.full((s_n, 2), np.nan)
    return DemonstrationModel(
        object_names=names,
        slice_times_s=slices_f * dt,
        slice_frames=slices_f,
        state_index=index,
        state_names=tuple(
            tuple(state_names[k][index[s, k]] for k in range(k_n)) for s in range(s_n)
        ),
        features=features,
        behaviour=behaviour,
        agent_xy_m=agent,
    )


def behaviour_names(model: DemonstrationModel) -> list[list[str]]:
    """(S, K) behaviour names, '' where unknown."""
    return [[Behaviour(int(b)).name if b >= 0 else "" for b in row] for row in model.behaviour]


BIN_FEATURE = STATE_FEATURES.index("bin")
TIME_FEATURE = STATE_FEATURES.index("time_s")


@dataclass(frozen=True)
class Synchronised:
    """Repeated demonstrations of one layout merged into one model (`synchronise`).
    `reference` is the medoid repeat, whose slices the model keeps; `costs` (R, R) the pairwise
    DTW costs of the repeats' state sequences; `paths[r]` repeat r's DTW path against the
    reference, (L, 2) pairs (reference slice, repeat r's slice); `pairing[r]` (K,) the index of
    repeat r's object paired with each of the model's objects (which are in the first repeat's
    order)."""

    model: DemonstrationModel
    reference: int
    costs: np.ndarray
    paths: tuple[np.ndarray, ...]
    pairing: tuple[np.ndarray, ...]

    @property
    def reference_costs(self) -> tuple[float, ...]:
        """Each repeat's DTW cost against the reference (0 for the reference itself)."""
        return tuple(float(c) for c in self.costs[self.reference])


def _look(name: str) -> tuple[str, str]:
    """'red_ball_3' -> ('red', 'ball')."""
    parts = name.rsplit("_", 2)
    if len(parts) != 3:
        raise ImitateError(f"object name {name!r} is not colour_shape_id")
    return parts[0], parts[1]


def pair_objects(reference: DemonstrationModel, other: DemonstrationModel) -> np.ndarray:
    """(K,) for each object of `reference`, the index of the object of `other` that is the same
    item: the same colour and shape (both sides see them), ties between look-alikes broken by
    the closest first-slice position (Hungarian assignment)."""
    if len(other.object_names) != len(reference.object_names):
        raise ImitateError(
            f"a repeat shows {len(other.object_names)} objects and the reference "
            f"{len(reference.object_names)}; perception lost or added an item, so repeated "
            "demonstrations of one layout cannot be synchronised (try less camera noise)"
        )
    ref_looks = [_look(n) for n in reference.object_names]
    other_looks = [_look(n) for n in other.object_names]
    pairing = np.full(len(ref_looks), -1, dtype=np.int64)
    for look in set(ref_looks):
        mine = [k for k, x in enumerate(ref_looks) if x == look]
        theirs = [k for k, x in enumerate(other_looks) if x == look]
        if len(theirs) != len(mine):
            raise ImitateError(
                f"the reference shows {len(mine)} {' '.join(look)}(s) and a repeat "
                f"{len(theirs)}; repeated demonstrations of one layout must show the same items"
            )
        a = reference.features[0][mine, :2]
        b = other.features[0][theirs, :2]
        cost = np.nan_to_num(np.linalg.norm(a[:, None] - b[None, :], axis=2), nan=1e3)
        rows, cols = linear_sum_assignment(cost)
        pairing[np.array(mine)[rows]] = np.array(theirs)[cols]
    return pairing


def _reordered(model: DemonstrationModel, pairing: np.ndarray) -> DemonstrationModel:
    """The model with its objects in the order `pairing` gives."""
    return replace(
        model,
        object_names=tuple(model.object_names[k] for k in pairing),
        state_index=model.state_index[:, pairing],
        state_names=tuple(tuple(row[k] for k in pairing) for row in model.state_names),
        features=model.features[:, pairing],
        behaviour=model.behaviour[:, pairing],
    )


def _majority(votes: np.ndarray, reference_vote: np.ndarray) -> np.ndarray:
    """Per column of (R, ...) integer votes, the most common value; a tie goes to the
    reference's vote if it is among the most common, else to the smallest of them."""
    values = np.unique(votes)
    counts = np.stack([(votes == v).sum(axis=0) for v in values])  # (V, ...)
    top = counts.max(axis=0)
    winner = values[np.argmax(counts == top, axis=0)]
    ref_count = (votes == reference_vote[None]).sum(axis=0)
    return np.where(ref_count == top, reference_vote, winner)


def _filled(seq: np.ndarray) -> np.ndarray:
    """(S, D) with each column's NaNs (a track not seen at a slice) replaced by the column's
    nearest earlier value, else its nearest later one; a column with no value becomes 0."""
    out = seq.copy()
    for col in out.T:
        valid = np.flatnonzero(np.isfinite(col))
        if not len(valid):
            col[:] = 0.0
            continue
        idx = np.searchsorted(valid, np.arange(len(col)), side="right") - 1
        col[:] = col[valid[np.maximum(idx, 0)]]
    return out


def synchronise(models: Sequence[DemonstrationModel], band: int | None = None) -> Synchronised:
    """Repeated demonstrations of one layout (same items, own speeds, paths and timing) ->
    one demonstration model, by DTW over their state sequences (`slice_vectors`).

    Objects are paired by look (`pair_objects`); a position perception missed at a slice
    takes the track's nearest earlier one for DTW (`_filled`). The reference is the medoid:
    the repeat whose summed DTW cost to all others is least. Every repeat is aligned to it;
    each reference slice a then gets one vote per repeat, from the repeat's slices that its
    path maps onto a: the median of their continuous features (positions, angle, rates) and
    agent position, and the bin and behaviour of the middle one of them. The merged slice
    takes the median of the votes' continuous values and the majority of their bins and
    behaviours (a tie keeps the reference's); slice times, state names and time features stay
    the reference's. So one repeat whose perception misread a slice is outvoted by the others,
    and a repeat that was merely slower maps several slices onto one and changes nothing."""
    if not models:
        raise ImitateError("synchronise needs at least one demonstration model")
    first = models[0]
    pairings = [pair_objects(first, m) for m in models]
    ordered = [_reordered(m, p) for m, p in zip(models, pairings, strict=True)]
    seqs = [_filled(m.slice_vectors()) for m in ordered]
    r_n = len(models)
    costs = np.zeros((r_n, r_n))
    for i in range(r_n):
        for j in range(i + 1, r_n):
            costs[i, j] = costs[j, i] = dtw(seqs[i], seqs[j], band=band).cost
    ref = int(np.argmin(costs.sum(axis=1)))
    base = ordered[ref]
    paths = tuple(dtw(seqs[ref], seqs[j], band=band).path for j in range(r_n))
    s_n, k_n, f_n = base.features.shape
    cont = np.empty((r_n, s_n, k_n, f_n))
    agent = np.empty((r_n, s_n, 2))
    bins = np.empty((r_n, s_n, k_n), dtype=np.int64)
    behaviour = np.empty((r_n, s_n, k_n), dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN features stay NaN
        for j, (m, path) in enumerate(zip(ordered, paths, strict=True)):
            for a in range(s_n):
                mapped = path[path[:, 0] == a, 1]
                cont[j, a] = np.nanmedian(m.features[mapped], axis=0)
                agent[j, a] = np.nanmedian(m.agent_xy_m[mapped], axis=0)
                mid = mapped[len(mapped) // 2]
                bins[j, a] = np.nan_to_num(m.features[mid, :, BIN_FEATURE], nan=-1.0)
                behaviour[j, a] = m.behaviour[mid]
        features = np.nanmedian(cont, axis=0)
        agent_xy = np.nanmedian(agent, axis=0)
    features[:, :, BIN_FEATURE] = _majority(bins, bins[ref])
    features[:, :, TIME_FEATURE] = base.features[:, :, TIME_FEATURE]
    merged = replace(base, features=features, agent_xy_m=agent_xy,
                     behaviour=_majority(behaviour, behaviour[ref]).astype(np.int8))
    return Synchronised(merged, ref, costs, paths, tuple(pairings))


def score_against(model: DemonstrationModel, other: DemonstrationModel,
                  band: int | None = None) -> float:
    """DTW cost of another execution's slice sequence against a demonstration model."""
    if len(other.object_names) != len(model.object_names):
        raise ImitateError(
            f"the execution has {len(other.object_names)} objects, the demonstration "
            f"{len(model.object_names)}; score executions of the same scene"
        )
    return dtw(model.slice_vectors(), other.slice_vectors(), band=band).cost
