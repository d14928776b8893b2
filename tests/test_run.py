"""`imitate run` end to end on a tiny layout: one verified recording holding every stage, a
report consistent with the exit code, and its argument errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader

from behaviours.log import CURVES_PATH
from behaviours.report import kind_text
from correspond.log import EXECUTION_PATH, INTERNAL_MODEL_PATH, REWARD_CURRENT_PATH, SEARCH_PATH
from imitate.cli import main

RERUN = Path(sys.executable).with_name("rerun")


def entity_rows(path: Path) -> dict[str, int]:
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).store().stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def test_run_writes_one_recording_with_every_stage(tmp_path, capsys):
    out, report = tmp_path / "run.rrd", tmp_path / "run.json"
    code = main([
        "run", "--objects", "1", "--iterations", "5", "--locations", "5", "--episodes", "300",
        "--closed-loop", "--cache", str(tmp_path / "cache"), "--out", str(out),
        "--report", str(report),
    ])
    data = json.loads(report.read_text())
    assert code == (0 if data["success"] else 1)
    assert data["success"] == (data["final_reward"] == 0.0)
    assert data["final_reward"] <= 0.0
    assert data["execution"]["closed_loop"] is True and data["execution"]["replans"] >= 0
    assert set(data["stage_seconds"]) == {"demonstrate", "observe", "model", "learn",
                                          "execute", "behaviours", "record"}
    assert 1 <= data["iterations"] <= 5 and len(data["rewards"]) == data["iterations"]
    assert data["observe"]["tracks"] >= 1 and data["demonstration"]["success"]
    printed = capsys.readouterr().out
    assert str(out) in printed.replace("\n", "")
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(out)], capture_output=True,
                            text=True)
    assert verify.returncode == 0, verify.stderr
    rows = entity_rows(out)
    paths = set(rows)
    assert rows["/camera/image"] == data["demonstration"]["frames"]
    assert rows[f"/{EXECUTION_PATH}/0/image"] == data["execution"]["frames"]
    assert rows[f"/{REWARD_CURRENT_PATH}"] >= data["iterations"]
    for prefix in ("/observe/tracks/", "/observe/fluents/", "/observe/behaviours/",
                   "/world/truth/objects/", f"/{SEARCH_PATH}/", f"/{INTERNAL_MODEL_PATH}/"):
        assert any(p.startswith(prefix) for p in paths), prefix
    assert "/observe/model" in paths
    n_behaviours = data["behaviours"]["instances"]
    assert n_behaviours >= 1
    kinds = [data["behaviours"][k] for k in ("moves_item", "moves_cart", "starts_at_end")]
    assert sum(k["count"] for k in kinds) == n_behaviours
    assert sum(k["reached"] for k in kinds) == data["behaviours"]["reached"]
    assert all(0 <= k["reached"] <= k["count"] for k in kinds)
    flat = " ".join(printed.replace("\u2502", " ").split())  # the table's text, unwrapped
    assert kind_text(data["behaviours"]) in flat
    assert {f"/{CURVES_PATH}/{k}" for k in range(n_behaviours)} <= paths
    assert f"/{CURVES_PATH}/{n_behaviours}" not in paths
    blueprints = RrdReader(out).blueprints()
    assert len(blueprints) == 1
    views = {c.entity_path for c in RrdReader(out).store(store=blueprints[0]).stream()
             if c.entity_path.startswith("/view/") and c.entity_path.count("/") == 2}
    assert len(views) >= 7  # frame + tracks, fluents, behaviour log, table, tree, pusher, reward


def test_run_rejects_bad_arguments_without_writing(tmp_path, capsys):
    out, report = tmp_path / "x.rrd", tmp_path / "x.json"
    for bad in (["--objects", "7"], ["--task", "juggle"], ["--iterations", "0"]):
        code = main(["run", *bad, "--out", str(out), "--report", str(report)])
        assert code == 2, bad
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and bad[1] in err[0], err
    assert main(["run", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["run", "--out", str(out), "--report", str(tmp_path / "x.txt")]) == 2
    assert not out.exists() and not report.exists()
