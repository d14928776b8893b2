"""The learned segmenter: training classes from the world, seeded training, weight files
checked on load, the shipped weights on a hard frame, and the command line's bad input."""

from __future__ import annotations

import gc
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from imitate.cli import main
from observe.background import HandSearch
from observe.detect import CodeDetector, IncrementalDetector
from observe.learned import (
    BIN,
    CLASSES,
    CODE_RGB,
    HELPER_SLOTS,
    OBJECT,
    Reading,
    TrainConfig,
    TrainingSet,
    WeightsError,
    _classify_batch,
    bins_from_classes,
    canonical,
    canonical_codes,
    class_map,
    classify,
    default_weights_path,
    detect_learned,
    episode_reading,
    inference,
    load_weights,
    save_weights,
    train_segmenter,
)
from observe.pipeline import detect_all, detect_and_track, drop_learned_strays
from observe.track import LEARNED_TRACKING, track
from world.demonstrator import demonstration_script
from world.episode import run_episode
from world.errors import ImitateError
from world.generate import generate_scene
from world.visuals import with_visuals

TINY = TrainConfig(episodes=4, steps=6, batch=2, crop_px=32, width=4)


def first_frames(physics, rng):
    yield from itertools.islice(demonstration_script(physics, rng), 40)


@pytest.fixture(scope="module")
def hard_data():
    spec = with_visuals(generate_scene("sort", 3, 3), "hard")
    classes = []
    episode = run_episode(spec, "hand", first_frames, 3,
                          on_render=lambda img, mask: classes.append(class_map(img, mask, spec)))
    return spec, episode, TrainingSet(episode.frames[::8], np.stack(classes)[::8], ("x",))


def test_classes_come_from_the_masks(hard_data):
    spec, episode, data = hard_data
    n = len(spec.objects)
    obj = (episode.masks >= 1) & (episode.masks <= n)
    got = np.stack([c for c in data.classes])
    assert np.all(np.isin(got[obj[::8]], (OBJECT, CLASSES.index("marker"))))
    assert not np.isin(got[~obj[::8]], (OBJECT, CLASSES.index("marker"))).any()
    assert (got == BIN).any()


def test_training_is_seeded(hard_data):
    *_, data = hard_data
    a = train_segmenter(data, TINY, torch.Generator().manual_seed(1)).state_dict()
    b = train_segmenter(data, TINY, torch.Generator().manual_seed(1)).state_dict()
    c = train_segmenter(data, TINY, torch.Generator().manual_seed(2)).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_too_few_episodes_is_refused():
    with pytest.raises(ValueError, match="too few"):
        TrainConfig(episodes=2).validate()


def test_weights_are_checked_on_load(hard_data, tmp_path: Path):
    *_, data = hard_data
    net = train_segmenter(data, TINY, torch.Generator().manual_seed(0))
    path = tmp_path / "w.pt"
    save_weights(net, path, 400, 250, {"seed": 0})
    loaded = load_weights(path, 400, 250)
    assert all(torch.equal(v, loaded.state_dict()[k]) for k, v in net.state_dict().items())
    with pytest.raises(WeightsError, match="for 400x250 px frames, these are 200x125"):
        load_weights(path, 200, 125)
    with pytest.raises(WeightsError, match="does not exist"):
        load_weights(tmp_path / "none.pt", 400, 250)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(WeightsError, match="truncated"):
        load_weights(cut, 400, 250)
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(WeightsError, match="not a segmenter"):
        load_weights(other, 400, 250)


def test_shipped_weights_find_the_items_of_a_hard_frame(hard_data):
    spec, episode, _ = hard_data
    path = default_weights_path()
    assert path.is_file() and path.stat().st_size < 5 * 2**20
    net = load_weights(None, 400, 250)
    classes = classify(net, episode.frames[:1])
    assert classes.classes.shape == classes.object_margin.shape == (1, 125, 200)
    bins, dets = detect_all(episode.frames[:1], episode.camera, "learned")
    assert [b.colour for b in bins] == [b.colour for b in sorted(spec.bins, key=lambda b: b.x_m)]
    truth = episode.camera.to_px(episode.truth.xy_m[0])
    found = np.array([d.xy_px for d in dets[0].objects])
    near = [np.min(np.hypot(*(found - p).T)) for p in truth]
    assert max(near) < 2.0
    assert len(found) == len(truth)  # the distractors are not objects


def test_bfloat16_inference_reads_the_frames_as_float32_does(hard_data):
    """Where the CPU runs the network in bfloat16 (`inference_dtype`), its classes and object
    outlines are float32's on all but a few pixels in 10,000."""
    _, episode, _ = hard_data
    net = load_weights(None, 400, 250)
    frames = episode.frames[:16]
    a, b = (_classify_batch(inference(net, dtype), frames)
            for dtype in (torch.float32, torch.bfloat16))
    assert a.classes.shape == b.classes.shape == (16, 125, 200)
    assert np.mean(a.classes != b.classes) < 1e-3
    assert np.mean((a.object_margin > 0) != (b.object_margin > 0)) < 1e-3
    assert (a.classes == OBJECT).sum() > 1000


def _same_detections(a, b) -> bool:
    """Frame detections equal field by field (as their reprs: a filled-in hand's depth is
    NaN), outline points included."""
    return repr(a) == repr(b) and all(
        (p.edge_px is None) == (q.edge_px is None)
        and (p.edge_px is None or np.array_equal(p.edge_px, q.edge_px))
        for fa, fb in zip(a, b, strict=True) for p, q in zip(fa.objects, fb.objects, strict=True))


def test_the_detector_reads_the_codes_as_it_reads_the_rgb_rendering(hard_data):
    """`CodeDetector` on the canonical codes finds what the detector finds on the RGB
    renderings they stand for, outline points and partial flags included."""
    _, episode, _ = hard_data
    frames = episode.frames
    seen = classify(load_weights(None, 400, 250), frames)
    codes, rgb = CodeDetector(CODE_RGB), IncrementalDetector()
    a = tuple(codes.detect(canonical_codes(seen, t, f)) for t, f in enumerate(frames))
    b = tuple(rgb.detect(canonical(seen, t, f)) for t, f in enumerate(frames))
    assert sum(len(fd.objects) for fd in a) >= 3 * len(frames)
    assert _same_detections(a, b)
    with pytest.raises(ImitateError, match="code frame"):
        CodeDetector(CODE_RGB).detect(frames[0])


def test_the_helper_process_changes_no_detection(hard_data, monkeypatch):
    """On two cores a forked helper process makes and reads most batches and the hand is
    searched for as detections come: the bins and detections equal those of classifying
    every frame first, reading each batch's codes with a reader of its own after and filling
    in the hand last, for any batch size (more batches than the helper may hold made), and on
    one core; torch's thread count is the caller's after."""
    import observe.learned

    _, episode, _ = hard_data
    frames, camera = episode.frames, episode.camera
    net = load_weights(None, 400, 250)
    threads = torch.get_num_threads()
    made_here: list[int] = []
    batch_detections = observe.learned._batch_detections

    def counted(net, batch_frames, reading):
        made_here.append(len(batch_frames))  # the helper's calls count in its own memory
        return batch_detections(net, batch_frames, reading)

    monkeypatch.setattr(observe.learned, "_batch_detections", counted)
    for cores, batch in ((2, 2), (2, 3), (1, 8)):
        monkeypatch.setattr(observe.learned, "usable_cores", lambda n=cores: n)
        seen = classify(net, frames, batch)
        read = [CodeDetector(CODE_RGB) for _ in range(0, len(frames), batch)]
        for reader in read:
            reader.agent_kind = "hand"  # `episode_reading`'s, tested below
        one = HandSearch(frames).fill(tuple(read[t // batch].detect(canonical_codes(seen, t, f))
                                            for t, f in enumerate(frames)))
        made_here.clear()
        bins, dets = detect_learned(net, frames, camera, batch)
        assert bins == bins_from_classes(seen.classes[0], frames[:15], camera)
        assert _same_detections(dets, one)
        assert torch.get_num_threads() == threads
        assert (sum(made_here) < len(frames)) == (cores == 2)
    assert len(frames) > (HELPER_SLOTS + 1) * 2


def test_tracking_the_detections_as_they_come_tracks_as_after_them(hard_data):
    """`detect_and_track` on the learned path (the tracker fed while the network works) gives
    the bins, detections and tracks of detecting every frame first and tracking after."""
    _, episode, _ = hard_data
    frames, camera, period = episode.frames, episode.camera, episode.frame_period_s
    bins, dets, tracks, seconds = detect_and_track(frames, camera, period, "learned")
    assert gc.isenabled()  # paused while detecting and tracking, not after
    bins_after, dets_after = detect_all(frames, camera, "learned")
    after = drop_learned_strays(track(dets_after, camera, period, bins_after, LEARNED_TRACKING),
                                frames)
    assert bins == bins_after and _same_detections(dets, dets_after)
    assert tracks.n_tracks == after.n_tracks >= 3
    assert np.array_equal(tracks.xy_px, after.xy_px, equal_nan=True)
    assert np.array_equal(tracks.visible, after.visible) and tracks.colour == after.colour
    assert seconds["detect"] > 0 and seconds["track"] > 0


def test_an_episode_is_read_as_codes_for_the_agent_its_frames_show(hard_data):
    """`episode_reading`: a hard demonstration's codes are clean (read as codes) and show the
    hand; frames of bare sky show no agent, so either is looked for."""
    _, episode, _ = hard_data
    net = inference(load_weights(None, 400, 250))
    assert episode_reading(net, episode.frames) == Reading(noisy=False, agent_kind="hand")
    sky = np.empty_like(episode.frames[:20])
    sky[:] = CODE_RGB[0]
    assert episode_reading(net, sky) == Reading(noisy=False, agent_kind=None)


def test_a_failing_or_dying_helper_is_reported_and_none_is_left(hard_data, monkeypatch):
    """An exception in the helper process comes back as an error naming it; a helper that
    dies says so; a reader that stops early leaves no helper running."""
    import multiprocessing
    import os

    import observe.learned

    _, episode, _ = hard_data
    frames, camera = episode.frames, episode.camera
    net = load_weights(None, 400, 250)
    monkeypatch.setattr(observe.learned, "usable_cores", lambda: 2)
    here = os.getpid()
    batch_detections = observe.learned._batch_detections

    def failing(how):
        def make(net, batch_frames, reading):
            if os.getpid() != here:
                if how == "raise":
                    raise ValueError("a batch the helper cannot make")
                os._exit(3)
            return batch_detections(net, batch_frames, reading)
        return make

    monkeypatch.setattr(observe.learned, "_batch_detections", failing("raise"))
    with pytest.raises(RuntimeError, match="helper process failed(.|\\n)*ValueError: a batch"):
        detect_learned(net, frames, camera, 4)
    monkeypatch.setattr(observe.learned, "_batch_detections", failing("die"))
    with pytest.raises(RuntimeError, match="helper process died"):
        detect_learned(net, frames, camera, 4)
    assert multiprocessing.active_children() == []
    monkeypatch.setattr(observe.learned, "_batch_detections", batch_detections)
    batches = observe.learned._detection_batches(net, frames, 4, helper=True)
    assert next(batches)[0] == 0 and len(multiprocessing.active_children()) == 1
    batches.close()
    assert multiprocessing.active_children() == []


def test_bad_weights_on_the_command_line(tmp_path: Path, capsys):
    rec = tmp_path / "d.rrd"
    assert main(["demo", "--task", "clean", "--seed", "0", "--objects", "1",
                 "--out", str(rec)]) == 0
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not torch")
    capsys.readouterr()
    out = tmp_path / "o.rrd"
    code = main(["observe", str(rec), "--perception", "learned", "--weights", str(bad),
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "truncated" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    code = main(["train-perception", "--episodes", "2", "--out", str(tmp_path / "w.pt")])
    err = capsys.readouterr().err
    assert code == 2 and "too few" in err and not (tmp_path / "w.pt").exists()


def test_stray_agent_pixels_leave_the_canonical_rendering():
    """Only the agent's largest region is painted as the agent: a speck of palm class beside
    an item would make the item look clipped by the hand."""
    from observe.learned import FINGER, PALM, _one_agent

    classes = np.zeros((40, 60), np.uint8)
    classes[2:12, 2:14] = PALM
    classes[12:14, 2:14] = FINGER
    classes[30:32, 40:42] = PALM  # a stray speck
    classes[25:29, 30:34] = OBJECT
    out = _one_agent(classes)
    assert (out[30:32, 40:42] == 0).all()
    assert (out[2:14, 2:14] == classes[2:14, 2:14]).all()
    assert (out[25:29, 30:34] == OBJECT).all()


def _still_tracks(centres, colour="red"):
    from observe.records import Tracks
    from world.camera import CameraModel

    t_n, k_n = 60, len(centres)
    xy = np.tile(np.array(centres, np.float64)[None], (t_n, 1, 1))
    return Tracks(tuple(range(k_n)), (colour,) * k_n, ("ball",) * k_n, np.full(k_n, 16.0), xy,
                  np.full((t_n, k_n), np.nan), np.ones((t_n, k_n), bool),
                  np.zeros((t_n, k_n), bool), np.full((t_n, k_n), -1, np.int8), "none",
                  np.full((t_n, 2), np.nan), 1 / 30, CameraModel(200, 100, 100.0), ())


def test_a_static_cross_is_a_decoy_and_a_static_ball_with_its_marker_is_not():
    """Averaged over the episode, the noise goes and the shapes show: a cross (four deep
    notches), a ring (a hole), a bar (elongated) are distractors; a ball whose marker notches
    its rim and a block are items."""
    import cv2

    from observe.learned import still_decoys

    red = (230, 30, 30)
    img = np.full((100, 200, 3), 235, np.uint8)
    cv2.circle(img, (25, 30), 8, red, -1)
    cv2.circle(img, (30, 27), 3, (255, 255, 255), -1)  # the marker, on the rim
    cv2.rectangle(img, (55, 22), (70, 37), red, -1)
    cv2.line(img, (92, 22), (108, 38), red, 4)
    cv2.line(img, (92, 38), (108, 22), red, 4)
    cv2.circle(img, (140, 30), 6, red, 4)  # a ring as the world draws it: hole 0.56 wide
    cv2.line(img, (162, 30), (188, 30), red, 5)
    rng = np.random.default_rng(0)
    frames = np.clip(img[None] + rng.normal(0, 24, (60, 100, 200, 3)), 0, 255).astype(np.uint8)
    tracks = _still_tracks([(25, 30), (62, 29), (100, 30), (140, 30), (175, 30)])
    assert still_decoys(tracks, frames) == [False, False, True, True, True]
    moving = replace(tracks, xy_px=tracks.xy_px + np.arange(60)[:, None, None])
    assert not any(still_decoys(moving, frames))


def _read_as_objects(img: np.ndarray):
    """A reading that calls every non-sky pixel of `img` an object (margin +1, else -1) at
    half resolution, as the network would: the canonical codes then show only how object
    pixels are coloured."""
    from observe.learned import Classified

    half = img[::2, ::2]
    obj = (half != 235).any(axis=2)
    margin = np.where(obj, 1.0, -1.0).astype(np.float32)[None]
    return Classified(np.where(obj, OBJECT, 0).astype(np.uint8)[None], margin,
                      np.full_like(margin, -1.0))


def test_touching_items_of_two_colours_keep_their_colours_when_one_is_small():
    """A small yellow ball resting on a green block in a bin (a quarter of their joined
    region) is painted yellow, not swallowed by the block's majority colour; the block stays
    green. And a lone item's outline of another hue (what blur leaves on a tinted bin) is not
    cut off as an item of that colour."""
    import cv2

    from world.spec import COLOURS, PALETTE_RGB

    code = {c: len(CLASSES) + k for k, c in enumerate(COLOURS)}
    img = np.full((60, 80, 3), 235, np.uint8)
    cv2.rectangle(img, (20, 30), (39, 49), PALETTE_RGB["green"], -1)  # 20 x 20 block
    cv2.circle(img, (30, 23), 6, PALETTE_RGB["yellow"], -1)  # 13 px ball on top of it
    cv2.rectangle(img, (55, 30), (72, 47), PALETTE_RGB["blue"], -1)  # a lone block ...
    cv2.rectangle(img, (54, 29), (73, 48), PALETTE_RGB["cyan"], 1)  # ... with a fringe
    codes = canonical_codes(_read_as_objects(img), 0, img)
    assert codes[23, 30] == code["yellow"] and codes[19, 30] == code["yellow"]
    assert codes[40, 30] == code["green"] and codes[32, 22] == code["green"]
    lone = codes[28:50, 53:75]
    assert (lone[lone >= len(CLASSES)] == code["blue"]).all()
