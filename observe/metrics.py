"""Tracking scores against ground truth: CLEAR-MOT (MOTA, ID switches, position error) and IDF1.

Written here rather than taken from `motmetrics`: its last release (1.4.0, 2022) calls
`np.asfarray`, which NumPy 2 removed, and it pulls in pandas for what is a few dozen lines.

Per frame, truth objects at least a third visible are the targets; objects less visible are
"don't care": a track on one of them is neither a match nor a false positive. Matching is
CLEAR-MOT's: last frame's pairs are kept while within the gate, the rest by Hungarian
assignment on pixel distance. IDF1 comes from the one-to-one truth-to-track assignment that
maximises the frames matched within the gate (Ristani et al. 2016).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from observe.records import Tracks
from world.camera import CameraModel
from world.errors import ImitateError
from world.truth import Truth

GATE_PX = 10.0


@dataclass(frozen=True)
class TrackingScores:
    mota: float
    idf1: float
    id_switches: int
    position_error_px: float
    matches: int
    misses: int
    false_positives: int
    targets: int

    def to_dict(self) -> dict:
        return asdict(self)


def _assign(dist: np.ndarray, gate_px: float) -> list[tuple[int, int]]:
    if dist.size == 0:
        return []
    rows, cols = linear_sum_assignment(np.where(dist < gate_px, dist, 1e9))
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if dist[i, j] < gate_px]


def tracking_scores(tracks: Tracks, truth: Truth, camera: CameraModel,
                    gate_px: float = GATE_PX) -> TrackingScores:
    """Score `tracks` against `truth` over the same frames."""
    if tracks.n_frames != truth.n_frames:
        raise ImitateError(
            f"tracks have {tracks.n_frames} frames but the truth has {truth.n_frames}; "
            "score a tracking run against the truth of the same recording"
        )
    gt_xy = camera.to_px(truth.xy_m)
    target = truth.visible()
    present = np.isfinite(truth.xy_m[..., 0])
    hyp_xy = tracks.xy_px
    n, k = target.shape[1], tracks.n_tracks
    last_match = np.full(n, -1)
    prev_pairs: dict[int, int] = {}
    idtp = np.zeros((n, k))
    hyp_counted = np.zeros(k)
    matches = misses = fps = switches = 0
    err_sum = 0.0
    for t in range(tracks.n_frames):
        g_idx = np.flatnonzero(target[t])
        h_idx = np.flatnonzero(tracks.visible[t])
        dist = np.linalg.norm(gt_xy[t, g_idx][:, None] - hyp_xy[t, h_idx][None], axis=2)
        pairs: dict[int, int] = {}
        g_pos = {g: a for a, g in enumerate(g_idx)}
        h_pos = {h: b for b, h in enumerate(h_idx)}
        for g, h in prev_pairs.items():
            if g in g_pos and h in h_pos and dist[g_pos[g], h_pos[h]] < gate_px:
                pairs[g] = h
        free_g = [a for a, g in enumerate(g_idx) if g not in pairs]
        taken = set(pairs.values())
        free_h = [b for b, h in enumerate(h_idx) if h not in taken]
        for a, b in _assign(dist[np.ix_(free_g, free_h)], gate_px):
            pairs[int(g_idx[free_g[a]])] = int(h_idx[free_h[b]])
        for g, h in pairs.items():
            if last_match[g] >= 0 and last_match[g] != h:
                switches += 1
            last_match[g] = h
            err_sum += float(dist[g_pos[g], h_pos[h]])
        matches += len(pairs)
        misses += len(g_idx) - len(pairs)
        taken = set(pairs.values())
        rest_h = [h for h in h_idx if h not in taken]
        dont_care = np.flatnonzero(present[t] & ~target[t])
        d2 = np.linalg.norm(gt_xy[t, dont_care][:, None] - hyp_xy[t, rest_h][None], axis=2)
        ignored = {rest_h[b] for _, b in _assign(d2, gate_px)}
        fps += len(rest_h) - len(ignored)
        counted = [h for h in h_idx if h not in ignored]
        hyp_counted[counted] += 1
        dall = np.linalg.norm(gt_xy[t, g_idx][:, None] - hyp_xy[t, counted][None], axis=2)
        for a, b in zip(*np.nonzero(dall < gate_px), strict=True):
            idtp[g_idx[a], counted[b]] += 1
        prev_pairs = pairs
    targets = int(target.sum())
    rows, cols = linear_sum_assignment(-idtp) if idtp.size else ([], [])
    id_tp = float(idtp[rows, cols].sum()) if idtp.size else 0.0
    denom = targets + float(hyp_counted.sum())
    return TrackingScores(
        mota=1.0 - (misses + fps + switches) / targets if targets else float("nan"),
        idf1=2.0 * id_tp / denom if denom else float("nan"),
        id_switches=switches,
        position_error_px=err_sum / matches if matches else float("nan"),
        matches=matches,
        misses=misses,
        false_positives=fps,
        targets=targets,
    )
