"""State features on both sides of the correspondence, and the pairs the distance network reads.

Internal state s (robot's own model), per scene item i in spec order:
    robot x_m; then per item: x_m of its place (a floor location or its bin's centre) and
    in_bin (1 if the place is a bin, else 0).
Observed slice j (from perception), per scene item i matched to a track:
    hand x_m, y_m; then per item: x_m, in_bin (perception's bin index >= 0), and a one-hot of
    the behaviour it leaves the state with (`world.vocabulary.Behaviour`, 8 codes).
Items are matched to tracks by colour and shape, which both sides know; ties between same-looking
items are broken by the closest first-slice position (Hungarian assignment).
Pair features for D(s, j): both vectors, then per item |x_int - x_obs| and
in_bin_int - in_bin_obs, so that "is item i where the demonstration had it" is one unit away
(`differences=False` leaves those out: D must then learn the relation itself, an ablation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from correspond.internal_model import InternalModel
from observe.model import DemonstrationModel
from world.errors import ImitateError
from world.spec import SceneSpec
from world.vocabulary import Behaviour

N_BEHAVIOURS = len(Behaviour)


@dataclass(frozen=True)
class FeatureSet:
    """Features of one demonstration against one internal model."""

    internal: np.ndarray  # (S, 1 + 2N)
    observed: np.ndarray  # (J, 2 + (2 + 8)N)
    item_x_int: np.ndarray  # (S, N)
    item_bin_int: np.ndarray  # (S, N)
    item_x_obs: np.ndarray  # (J, N)
    item_bin_obs: np.ndarray  # (J, N)

    @property
    def pair_size(self) -> int:
        return self.pair_size_with(differences=True)

    def pair_size_with(self, differences: bool) -> int:
        n = self.item_x_int.shape[1]
        return self.internal.shape[1] + self.observed.shape[1] + (2 * n if differences else 0)


def parse_track_name(name: str) -> tuple[str, str]:
    """'red_ball_3' -> ('red', 'ball')."""
    parts = name.split("_")
    if len(parts) < 3:
        raise ImitateError(f"track name {name!r} is not colour_shape_id")
    return parts[0], parts[1]


def match_items(spec: SceneSpec, demo: DemonstrationModel) -> np.ndarray:
    """For each scene item, the index of its track in the demonstration model."""
    looks = [parse_track_name(n) for n in demo.object_names]
    first_x = demo.features[0, :, 0]
    match = np.full(len(spec.objects), -1, dtype=np.int64)
    for colour, shape in {(o.colour, o.shape) for o in spec.objects}:
        items = [i for i, o in enumerate(spec.objects) if (o.colour, o.shape) == (colour, shape)]
        tracks = [k for k, look in enumerate(looks) if look == (colour, shape)]
        if len(tracks) < len(items):
            raise ImitateError(
                f"the demonstration shows {len(tracks)} {colour} {shape}(s) but the scene has "
                f"{len(items)}; perception lost an item, so the two cannot be matched"
            )
        cost = np.abs(
            np.array([spec.objects[i].x_m for i in items])[:, None] - first_x[tracks][None, :]
        )
        rows, cols = linear_sum_assignment(np.nan_to_num(cost, nan=1e3))
        for r, c in zip(rows, cols, strict=True):
            match[items[r]] = tracks[c]
    return match


def feature_set(spec: SceneSpec, model: InternalModel, demo: DemonstrationModel) -> FeatureSet:
    n = len(spec.objects)
    places = model.states[:, 1:]
    x_int = model.place_x_m(places)
    bin_int = (places >= model.n_locations).astype(np.float64)
    robot_x = model.cart_x_m[model.states[:, 0]]
    internal = np.concatenate(
        [robot_x[:, None], np.stack([x_int, bin_int], axis=2).reshape(len(places), 2 * n)], axis=1
    )
    match = match_items(spec, demo)
    feats = demo.features[:, match, :]
    x_obs = np.nan_to_num(feats[:, :, 0], nan=0.0)
    bin_obs = (np.nan_to_num(feats[:, :, 6], nan=-1.0) >= 0).astype(np.float64)
    behaviour = demo.behaviour[:, match]
    one_hot = np.zeros((demo.n_slices, n, N_BEHAVIOURS))
    valid = behaviour >= 0
    one_hot[np.nonzero(valid) + (behaviour[valid],)] = 1.0
    per_item = np.concatenate([x_obs[:, :, None], bin_obs[:, :, None], one_hot], axis=2)
    observed = np.concatenate(
        [np.nan_to_num(demo.agent_xy_m, nan=0.0), per_item.reshape(demo.n_slices, -1)], axis=1
    )
    return FeatureSet(
        internal=internal,
        observed=observed,
        item_x_int=x_int,
        item_bin_int=bin_int,
        item_x_obs=x_obs,
        item_bin_obs=bin_obs,
    )


def pair_features(fs: FeatureSet, states: np.ndarray, slices: np.ndarray,
                  differences: bool = True) -> np.ndarray:
    """(P, pair_size_with(differences)) features for the pairs (states[p], slices[p])."""
    parts = [fs.internal[states], fs.observed[slices]]
    if differences:
        parts += [np.abs(fs.item_x_int[states] - fs.item_x_obs[slices]),
                  fs.item_bin_int[states] - fs.item_bin_obs[slices]]
    return np.concatenate(parts, axis=1)


def hand_distance(fs: FeatureSet, states: np.ndarray, slices: np.ndarray) -> np.ndarray:
    """(P,) a hand-made D for the ablations: the summed |x_int - x_obs| over the items."""
    return np.abs(fs.item_x_int[states] - fs.item_x_obs[slices]).sum(axis=1)
