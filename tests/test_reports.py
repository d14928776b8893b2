"""One report shape across commands (docs/design.md, "Reports"): every report holds
`schema_version` and `command` at its top level, and the same thing sits at the same key path
in every command's report; and what the viewer shows of `run`'s recording on any timeline."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rerun.chunk import RrdReader

from imitate.cli import main
from imitate.summary import REPORT_SCHEMA_VERSION
from world.spec import COLOURS

TINY = ("--objects", "1", "--locations", "5")


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """Every command that writes a report, once each on a tiny problem."""
    d = tmp_path_factory.mktemp("reports")
    cache = ("--cache", str(d / "cache"))
    argvs = {
        "demo": ["demo", "--task", "clean", "--seed", "0", "--for-pusher", "--observe",
                 *TINY, *cache, "--out", str(d / "demo.rrd")],
        "observe": ["observe", str(d / "demo.rrd"), "--out", str(d / "observe.rrd")],
        "run": ["run", *TINY, "--iterations", "2", "--episodes", "50", *cache,
                "--out", str(d / "run.rrd")],
        "learn": ["learn", "--task", "clean", "--seed", "0", *TINY, "--iterations", "1", *cache,
                  "--out", str(d / "learn.rrd")],
        "behaviours": ["behaviours", "--task", "clean", "--seed", "0", "--demos", "1", *TINY,
                       "--unseen", "1", "--new", "1", "--episodes", "50", *cache,
                       "--library", str(d / "lib"), "--out", str(d / "behaviours.rrd")],
        "model": ["model", "--task", "clean", "--seed", "0", *TINY, *cache],
    }
    out = {}
    for name, argv in argvs.items():
        report = d / f"{name}.json"
        code = main([*argv, "--report", str(report)])
        assert code in (0, 1), f"imitate {name} exited {code}"  # 1: a task failed, report kept
        out[name] = json.loads(report.read_text())
    return out


def key_paths(value: Any, prefix: str = "") -> set[str]:
    """Dotted key paths of a JSON value; a list of objects contributes its first's as `[]`."""
    if isinstance(value, dict):
        paths = {prefix} if prefix else set()
        for key, item in value.items():
            paths |= key_paths(item, f"{prefix}.{key}" if prefix else key)
        return paths
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return key_paths(value[0], f"{prefix}[]")
    return {prefix}


def test_every_report_holds_its_schema_version_and_command(reports):
    assert set(reports) == {"demo", "observe", "run", "learn", "behaviours", "model"}
    for name, report in reports.items():
        assert report["schema_version"] == REPORT_SCHEMA_VERSION == 1
        assert isinstance(report["schema_version"], int)
        assert report["command"] == name


def test_task_seed_and_objects_at_the_top_of_every_command_that_has_them(reports):
    for name, report in reports.items():
        if name == "observe":  # reads a recording: its task and seed are the recording's
            continue
        assert (report["task"], report["seed"], report["objects"]) == ("clean", 0, 1), name


def test_the_observe_block_has_one_shape_wherever_perception_ran(reports):
    shapes = {name: key_paths(reports[name]["observe"]) for name in ("demo", "observe", "run")}
    assert shapes["demo"] == shapes["observe"] == shapes["run"]
    for path in ("tracking.mota", "tracking.idf1", "segmentation.frame_accuracy",
                 "segmentation.changepoint_f1", "objects[].final_bin", "demonstration_states",
                 "tracks"):
        assert path in shapes["run"], path
    for name, report in reports.items():
        paths = key_paths(report)
        assert not {p for p in paths if p.split(".")[0] in ("tracking", "segmentation")}, name
        assert "observe.scores" not in paths, name


def test_final_bin_is_the_bins_colour_in_truth_and_in_perception(reports):
    truth = [item["final_bin"] for item in reports["demo"]["items"]]
    for name in ("demo", "observe"):
        seen = [o["final_bin"] for o in reports[name]["observe"]["objects"]]
        assert sorted(seen, key=str) == sorted(truth, key=str), name
    assert all(b in COLOURS for b in truth)  # the hand binned the item


def static_column(path: Path, entity: str, column: str) -> list:
    values = [chunk.to_record_batch().column(column).to_pylist()
              for chunk in RrdReader(path).store().stream()
              if chunk.entity_path == entity and column in chunk.to_record_batch().schema.names]
    assert len(values) == 1, f"{entity} {column}: {len(values)} chunks"
    return values[0]


def test_run_recording_shows_learning_and_names_its_fluents_on_every_timeline(reports):
    """The viewer opens on `frame`: the reward per iteration and the last search tree are
    static copies, and each fluent's legend names its track rather than `0/x`."""
    run = Path(reports["run"]["out"])
    ((chart,),) = static_column(run, "/correspond/final/rewards", "BarChart:values")
    np.testing.assert_allclose(chart["buffer"], reports["run"]["rewards"], atol=1e-6)
    assert static_column(run, "/correspond/final/search/0", "GraphNodes:node_ids")[0]
    for o in reports["run"]["observe"]["objects"]:
        (names,) = static_column(run, f"/observe/fluents/{o['track_id']}/x",
                                 "SeriesLines:names")
        assert names == [f"{o['colour']} {o['shape']} {o['track_id']}"]
