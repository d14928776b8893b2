"""`imitate behaviours` on a tiny problem: a verified recording and the report's keys."""

import json
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader

from behaviours.log import CURVES_PATH, LIBRARY_PATH, Q_PATH, ROLLOUTS_PATH, SPEEDUP_PATH
from behaviours.report import GENERIC_JUDGEMENT
from imitate.cli import main

RERUN = str(Path(sys.executable).with_name("rerun"))


def test_bad_arguments_exit_2(tmp_path, capsys):
    code = main(["behaviours", "--task", "clean", "--seed", "0", "--demos", "0",
                 "--library", str(tmp_path), "--out", str(tmp_path / "a.rrd"),
                 "--report", str(tmp_path / "r.json")])
    assert code == 2
    assert "--demos" in capsys.readouterr().err


def test_library_that_is_a_file_exits_2(tmp_path, capsys):
    (tmp_path / "lib").write_text("x")
    code = main(["behaviours", "--task", "clean", "--seed", "0", "--library",
                 str(tmp_path / "lib"), "--out", str(tmp_path / "a.rrd"),
                 "--report", str(tmp_path / "r.json")])
    assert code == 2
    assert "is a file" in capsys.readouterr().err


def test_tiny_run_writes_verified_recording_and_report(tmp_path):
    out, report = tmp_path / "b.rrd", tmp_path / "b.json"
    code = main(["behaviours", "--task", "clean", "--seed", "0", "--demos", "2",
                 "--objects", "1", "--locations", "5", "--unseen", "2", "--new", "1",
                 "--episodes", "300",
                 "--library", str(tmp_path / "lib"), "--cache", str(tmp_path / "cache"),
                 "--out", str(out), "--report", str(report)])
    assert code == 0
    subprocess.run([RERUN, "rrd", "verify", str(out)], check=True, capture_output=True)
    data = json.loads(report.read_text())
    for key in ("behaviour_success", "generic_unseen_success", "library_speedup",
                "library_iteration_speedup", "per_behaviour", "behaviours"):
        assert key in data
    assert data["generic_unseen_judged_by"] == GENERIC_JUDGEMENT
    assert data["generic_unseen_judged_by"].startswith("observed end state")
    (new,) = data["library"]["new_layouts"]
    assert new["nodes_without"] > 0 and new["nodes_with"] > 0
    assert data["library_speedup"] == new["nodes_without"] / new["nodes_with"]
    assert data["behaviour_instances"] == len(data["behaviours"]) > 0
    assert 0.0 <= data["behaviour_success"] <= 1.0
    assert (tmp_path / "lib" / "library.npz").is_file()
    for key, trained in data["library"]["trained_on"].items():
        performed = [b for b in data["behaviours"] if f"{b['label']}/{b['shape']}" == key
                     and b["start_state"] != b["end_state"]]
        assert trained["instances"] == len(performed) > 0
        assert trained["moving"] == sum(b["start_state"][1:] != b["end_state"][1:]
                                        for b in performed)
    rows = data["behaviours"]
    kinds = {"moves_item": [b for b in rows if b["start_state"][1:] != b["end_state"][1:]],
             "moves_cart": [b for b in rows if b["start_state"][1:] == b["end_state"][1:]
                            and b["start_state"] != b["end_state"]],
             "starts_at_end": [b for b in rows if b["start_state"] == b["end_state"]]}
    for kind, members in kinds.items():
        assert data["kinds"][kind] == {"count": len(members),
                                       "reached": sum(b["reached"] for b in members)}, kind
    assert any(layout["attempts"] for layout in data["generic_unseen"])
    for layout in data["generic_unseen"]:
        assert len(layout["attempts"]) == layout["instances"]
        assert sum(a["reached"] for a in layout["attempts"]) == layout["reached"]
        assert all(f"{a['label']}/{a['shape']}" in data["library"]["trained_on"]
                   for a in layout["attempts"])
    paths = {c.entity_path for c in RrdReader(out).store().stream()}
    assert {f"/{ROLLOUTS_PATH}/0/image", f"/{CURVES_PATH}/0", f"/{Q_PATH}/0",
            f"/{LIBRARY_PATH}", f"/{SPEEDUP_PATH}"} <= paths
