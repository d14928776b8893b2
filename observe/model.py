"""The demonstration model by time slicing (thesis ch. 4, Table 4.1).

Every object's event-driven fluent is a list of states at its change times. The model's slices
are the union of all objects' change times; at each slice every object has a state, and an
object with no change at a slice keeps its previous state (the thesis: "Object 1 has no state
transition at time 6.7 so it is treated as the same state at time 5.2").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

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


def align_demonstrations(
    models: Sequence[DemonstrationModel], band: int | None = None
) -> tuple[DemonstrationModel, np.ndarray]:
    """Several demonstrations of one scene -> one model: the medoid under DTW cost (the
    demonstration closest to all others), its slice features replaced by the mean of every
    demonstration's slices that DTW maps onto them. Objects pair up by name order (the same
    scene gives the same colours and shapes). Returns the model and the (M, M) cost matrix."""
    if not models:
        raise ImitateError("align_demonstrations needs at least one demonstration model")
    k_ref = len(models[0].object_names)
    for m in models:
        if len(m.object_names) != k_ref:
            raise ImitateError(
                f"demonstrations differ in object count ({len(m.object_names)} vs {k_ref}); "
                "align demonstrations of one scene"
            )
    seqs = [m.slice_vectors() for m in models]
    m_n = len(models)
    cost = np.zeros((m_n, m_n))
    for i in range(m_n):
        for j in range(i + 1, m_n):
            cost[i, j] = cost[j, i] = dtw(seqs[i], seqs[j], band=band).cost
    ref = int(np.argmin(cost.sum(axis=1)))
    base = models[ref]
    total = base.features.copy()
    count = np.ones(base.n_slices)
    for j in range(m_n):
        if j == ref:
            continue
        path = dtw(seqs[ref], seqs[j], band=band).path
        for a, b in path:
            total[a] += models[j].features[b]
            count[a] += 1
    mean = total / count[:, None, None]
    aligned = DemonstrationModel(
        object_names=base.object_names,
        slice_times_s=base.slice_times_s,
        slice_frames=base.slice_frames,
        state_index=base.state_index,
        state_names=base.state_names,
        features=mean,
        behaviour=base.behaviour,
        agent_xy_m=base.agent_xy_m,
    )
    return aligned, cost


def score_against(model: DemonstrationModel, other: DemonstrationModel,
                  band: int | None = None) -> float:
    """DTW cost of another execution's slice sequence against a demonstration model."""
    if len(other.object_names) != len(model.object_names):
        raise ImitateError(
            f"the execution has {len(other.object_names)} objects, the demonstration "
            f"{len(model.object_names)}; score executions of the same scene"
        )
    return dtw(model.slice_vectors(), other.slice_vectors(), band=band).cost
