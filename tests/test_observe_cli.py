"""`imitate observe` and `imitate demo --observe`, run in-process on short demonstrations."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bad_recordings import write_without_images
from rerun.chunk import RrdReader

from imitate.cli import main
from observe.io import read_recording

TASK, SEED, OBJECTS = "clean", 3, 2
RERUN = str(Path(sys.executable).with_name("rerun"))
REPORT_KEYS = {"frames", "frames_per_second", "stage_seconds", "tracking", "segmentation",
               "demonstration_states", "objects"}


def run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def entity_rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).store().stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def observed(tmp_path_factory: pytest.TempPathFactory):
    """A demo recording, and `imitate observe` run on it: (input, output, the report's
    `observe` block)."""
    d = tmp_path_factory.mktemp("observe")
    demo, out, report = d / "demo.rrd", d / "observed.rrd", d / "report.json"
    assert main(["demo", "--task", TASK, "--seed", str(SEED), "--objects", str(OBJECTS),
                 "--out", str(demo)]) == 0
    assert main(["observe", str(demo), "--out", str(out), "--report", str(report)]) == 0
    return demo, out, json.loads(report.read_text())["observe"]


def test_observed_recording_verifies_and_stands_alone(observed):
    demo, out, report = observed
    result = subprocess.run([RERUN, "rrd", "verify", str(out)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    rows = entity_rows(out)
    frames = report["frames"]
    assert rows["/camera/image"] == frames
    assert rows["/observe/detections"] == frames
    for obj in report["objects"]:
        tid = obj["track_id"]
        assert rows[f"/observe/tracks/{tid}"] == obj["frames_seen"] > 0
        assert rows[f"/observe/tracks/{tid}/trail"] == obj["frames_seen"]
        assert rows[f"/observe/fluents/{tid}/x"] > 0
        assert rows[f"/observe/behaviours/{tid}"] >= 1
    for path in ("/observe/model", "/observe/scores", "/observe/dtw/perception_vs_truth/cost",
                 "/world/scene"):
        assert rows[path] == 1
    source, copy = read_recording(demo), read_recording(out)
    assert copy.frames.tobytes() == source.frames.tobytes()
    assert copy.spec == source.spec
    assert copy.truth.names == source.truth.names
    np.testing.assert_array_equal(copy.truth.xy_px, source.truth.xy_px)
    np.testing.assert_array_equal(copy.truth.labels, source.truth.labels)
    assert copy.truth.behaviour_texts == source.truth.behaviour_texts


def test_report_holds_scores_on_a_clean_scene(observed):
    _, _, report = observed
    assert REPORT_KEYS <= set(report)
    assert report["frames"] > 30 and report["frames_per_second"] > 0
    assert set(report["stage_seconds"]) == {"detect", "track", "fluents", "segment", "model"}
    t = report["tracking"]
    assert {"mota", "idf1", "id_switches", "position_error_px"} <= set(t)
    assert t["mota"] >= 0.95 and t["idf1"] >= 0.95 and t["position_error_px"] < 1.0
    assert set(report["segmentation"]) >= {"frame_accuracy", "changepoint_f1"}
    assert report["segmentation"]["frame_accuracy"] >= 0.9
    assert report["demonstration_states"] >= 2
    assert len(report["objects"]) == OBJECTS
    assert all(o["final_bin"] is not None for o in report["objects"])  # the task succeeded


def test_same_input_gives_an_equal_recording(observed, tmp_path: Path):
    demo, out, _ = observed
    again = tmp_path / "again.rrd"
    assert main(["observe", str(demo), "--out", str(again)]) == 0
    same = subprocess.run([RERUN, "rrd", "compare", str(out), str(again)],
                          capture_output=True, text=True)
    assert same.returncode == 0, same.stdout + same.stderr
    differs = subprocess.run([RERUN, "rrd", "compare", str(out), str(demo)],
                             capture_output=True, text=True)
    assert differs.returncode != 0


@pytest.mark.parametrize(
    ("make", "problem"),
    [
        (None, "does not exist"),
        (lambda p: p.write_text("a text file, renamed\n"), "not a readable Rerun .rrd file"),
        (write_without_images, "no camera/image frames"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_output(make, problem, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture):
    source = tmp_path / "in.rrd"
    if make is not None:
        make(source)
    before = sorted(tmp_path.iterdir())
    code, _, err = run(capsys, "observe", str(source), "--out", str(tmp_path / "out.rrd"),
                       "--report", str(tmp_path / "out.json"))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and problem in err, err
    assert "Traceback" not in err
    assert sorted(tmp_path.iterdir()) == before


def test_demo_observe_writes_both(observed, tmp_path: Path, capsys: pytest.CaptureFixture):
    _, _, plain = observed
    out, report = tmp_path / "both.rrd", tmp_path / "both.json"
    code, stdout, err = run(capsys, "demo", "--task", TASK, "--seed", str(SEED), "--objects",
                            str(OBJECTS), "--observe", "--out", str(out), "--report", str(report))
    assert code == 0, err
    data = json.loads(report.read_text())
    assert data["success"] is True and REPORT_KEYS <= set(data["observe"])
    rows = entity_rows(out)
    assert rows["/camera/image"] == data["frames"] == rows["/observe/detections"]
    assert rows["/world/truth/masks"] >= data["frames"]
    assert any(p.startswith("/observe/tracks/") for p in rows)
    assert any(p.startswith("/world/truth/objects/") for p in rows)
    # the same frames perceived in one go or from the recording give the same result
    assert data["observe"]["tracking"] == plain["tracking"]
    assert data["observe"]["segmentation"] == plain["segmentation"]
    assert data["observe"]["demonstration_states"] == plain["demonstration_states"]
    assert "perception" in stdout
