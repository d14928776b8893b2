"""`imitate learn` end to end on a tiny problem, and its argument errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader  # noqa: F401  (the reader must import: recordings are read back)

from imitate.cli import main

RERUN = Path(sys.executable).with_name("rerun")


def test_learn_writes_a_verified_recording_and_a_report(tmp_path, capsys):
    out, report = tmp_path / "learn.rrd", tmp_path / "learn.json"
    code = main([
        "learn", "--task", "clean", "--seed", "1", "--objects", "1", "--locations", "5",
        "--iterations", "3", "--cache", str(tmp_path / "cache"),
        "--out", str(out), "--report", str(report),
    ])
    data = json.loads(report.read_text())
    assert code == (0 if data["success"] else 1)
    for key in ("internal_states", "actions", "iterations", "final_reward", "success"):
        assert key in data
    assert data["actions"] == 5 + 4
    assert len(data["iterations"]) == 3
    assert {"current_reward", "new_reward", "nodes_expanded"} <= set(data["iterations"][0])
    assert all(r["current_reward"] <= 0 for r in data["iterations"])
    assert data["closed_loop"] is False and data["final_replans"] == [0]
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True,
                            text=True)
    assert verify.returncode == 0, verify.stderr
    assert list((tmp_path / "cache").glob("internal-*.npz"))


def test_learn_rejects_bad_arguments_without_writing(tmp_path, capsys):
    out, report = tmp_path / "x.rrd", tmp_path / "x.json"
    code = main(["learn", "--task", "clean", "--seed", "0", "--update", "sideways",
                 "--out", str(out), "--report", str(report)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sideways" in err[0]
    code = main(["learn", "--task", "clean", "--seed", "0", "--objects", "7",
                 "--out", str(out), "--report", str(report)])
    assert code == 2
    assert not out.exists() and not report.exists()


def test_learn_with_a_preset_refuses_its_own_settings(tmp_path, capsys):
    out, report = tmp_path / "x.rrd", tmp_path / "x.json"
    code = main(["learn", "--task", "clean", "--seed", "0", "--preset", "thesis",
                 "--locations", "10", "--out", str(out), "--report", str(report)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "leave out --objects and --locations" in err[0]
    assert not out.exists() and not report.exists()
