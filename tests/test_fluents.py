"""Time-driven fluents from tracks: units, smoothing, rates, gaps and angle unwrapping."""

import math

import numpy as np
import pytest

from observe.fluents import FluentConfig, bridge_gaps, fluents_from_tracks, unwrap_angle
from observe.records import Tracks
from world.camera import CameraModel
from world.errors import ImitateError

CAM = CameraModel.for_arena(4.0, 2.5, 400, 250)
DT = 1 / 30


def _tracks(xy_m: np.ndarray, angle: np.ndarray, shapes=("ball",)) -> Tracks:
    t_n, k_n = angle.shape
    xy_px = CAM.to_px(xy_m)
    vis = np.isfinite(xy_px[..., 0])
    return Tracks(
        track_ids=tuple(range(k_n)), colour=("red",) * k_n, shape=tuple(shapes),
        size_px=np.full(k_n, 16.0), xy_px=xy_px, angle_rad=angle, visible=vis,
        partial=np.zeros_like(vis), in_bin=np.full((t_n, k_n), -1, np.int8), agent="none",
        agent_xy_px=np.full((t_n, 2), np.nan), frame_period_s=DT, camera=CAM, bins=(),
    )


def test_ballistic_flight_gives_gravity_and_constant_drift():
    t = np.arange(40) * DT
    x = 1.0 + 0.5 * t
    y = 2.0 + 1.0 * t - 0.5 * 9.81 * t**2
    angle = (0.2 + 3.0 * t + math.pi) % (2 * math.pi) - math.pi  # a spinning ball's marker
    fl = fluents_from_tracks(_tracks(np.stack([x, y], -1)[:, None], angle[:, None]))
    np.testing.assert_allclose(fl.x_m[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(fl.y_m[:, 0], y, atol=1e-9)
    np.testing.assert_allclose(fl.vx_mps[:, 0], 0.5, atol=1e-6)
    np.testing.assert_allclose(fl.vy_mps[:, 0], 1.0 - 9.81 * t, atol=1e-6)
    np.testing.assert_allclose(fl.omega_radps[:, 0], 3.0, atol=1e-6)
    np.testing.assert_allclose(fl.angle_rad[:, 0], 0.2 + 3.0 * t, atol=1e-9)


def test_block_angles_unwrap_with_a_quarter_turn_period():
    t = np.arange(30) * DT
    true = 4.0 * t  # more than a quarter turn; the image shows it modulo pi/2
    seen = (true + math.pi / 4) % (math.pi / 2) - math.pi / 4
    np.testing.assert_allclose(unwrap_angle(seen, math.pi / 2), true, atol=1e-9)
    xy = np.stack([np.full(30, 1.0), np.full(30, 0.7)], -1)[:, None]
    fl = fluents_from_tracks(_tracks(xy, seen[:, None], shapes=("block",)))
    np.testing.assert_allclose(fl.omega_radps[:, 0], 4.0, atol=1e-6)


def test_short_gaps_are_bridged_and_long_gaps_stay_missing():
    v = np.arange(40, dtype=float)
    v[5:8] = np.nan  # 3 frames
    v[20:35] = np.nan  # 15 frames
    out = bridge_gaps(v, max_gap_frames=12)
    np.testing.assert_allclose(out[5:8], [5, 6, 7])
    assert np.isnan(out[20:35]).all()
    xy = np.stack([v * 0.01, np.full(40, 1.0)], -1)[:, None]
    fl = fluents_from_tracks(_tracks(xy, np.zeros((40, 1))))
    assert fl.observed[5:8, 0].all() and not fl.observed[20:35, 0].any()
    assert np.isfinite(fl.vx_mps[:20, 0]).all() and np.isnan(fl.vx_mps[20:35, 0]).all()


def test_smoothing_reduces_pixel_noise_on_rates():
    rng = np.random.default_rng(3)
    t = np.arange(90) * DT
    xy = np.stack([1.0 + 0.3 * t, np.full(90, 0.7)], -1)[:, None]
    tracks = _tracks(xy, np.zeros((90, 1)))
    noisy = tracks.xy_px + rng.normal(0, 0.2, tracks.xy_px.shape)
    fl = fluents_from_tracks(
        Tracks(**{**tracks.__dict__, "xy_px": noisy}), FluentConfig(window_frames=9)
    )
    raw_rate = np.diff(fl.raw_xy_m[:, 0, 0]) / DT
    assert np.std(fl.vx_mps[5:-5, 0] - 0.3) < 0.5 * np.std(raw_rate - 0.3)


def test_bad_configs_are_refused():
    with pytest.raises(ImitateError, match="odd"):
        FluentConfig(window_frames=6).validate()
    with pytest.raises(ImitateError, match="polyorder"):
        FluentConfig(window_frames=5, polyorder=5).validate()


def test_fluents_are_logged_as_scalars_per_track(tmp_path):
    import rerun as rr
    from rerun.chunk import RrdReader

    from observe.stage_log import log_fluents

    t = np.arange(12) * DT
    xy = np.stack([1.0 + 0.5 * t, 2.0 - 0.5 * 9.81 * t**2], -1)[:, None]
    fl = fluents_from_tracks(_tracks(xy, np.zeros((12, 1))))
    path = tmp_path / "fluents.rrd"
    rec = rr.RecordingStream(application_id="imitate", recording_id="t",
                             batcher_config=rr.ChunkBatcherConfig.NEVER())
    rec.save(path)
    log_fluents(rec, fl)
    rec.flush()
    rec.disconnect()
    got = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            got[chunk.entity_path] = [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
    assert set(got) == {f"/observe/fluents/0/{n}" for n in ("x", "y", "angle", "vx", "vy", "omega")}
    np.testing.assert_allclose(got["/observe/fluents/0/vx"], 0.5, atol=1e-6)
    assert len(got["/observe/fluents/0/y"]) == 12
