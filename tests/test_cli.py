"""The `imitate` command line, run in-process: demo end to end, bad input, bench."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import re
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from imitate.cli import COMMANDS, build_parser, main
from world.generate import generate_scene

REPORT_KEYS = {"task", "seed", "frames", "duration_s", "success", "objects",
               "frames_per_second", "out"}


def run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def image_rows(path: Path) -> int:
    store = RrdReader(path).store()
    return sum(c.num_rows for c in store.stream() if c.entity_path == "/camera/image")


def test_demo_writes_recording_and_report(tmp_path: Path, capsys: pytest.CaptureFixture):
    out, report = tmp_path / "demo.rrd", tmp_path / "demo.json"
    code, stdout, err = run(capsys, "demo", "--task", "clean", "--seed", "3", "--objects", "1",
                            "--out", str(out), "--report", str(report))
    assert code == 0, err
    data = json.loads(report.read_text())
    assert REPORT_KEYS <= set(data)
    assert (data["task"], data["seed"], data["objects"]) == ("clean", 3, 1)
    assert data["success"] is True
    assert data["frames"] == image_rows(out) > 30
    assert data["duration_s"] == pytest.approx((data["frames"] - 1) / 30.0)
    assert "success" in stdout and str(out) in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.json", "demo.rrd"]


def test_demo_from_scene_file_with_noise(tmp_path: Path, capsys: pytest.CaptureFixture):
    scene = tmp_path / "scene.json"
    scene.write_text(generate_scene("sort", 5, 1).to_json())
    out = tmp_path / "demo.rrd"
    code, _, err = run(capsys, "demo", "--scene", str(scene), "--seed", "1", "--noise", "8",
                       "--out", str(out))
    assert code == 0, err
    docs = [c for c in RrdReader(out).store().stream() if c.entity_path == "/world/scene"]
    spec = json.loads(docs[0].to_record_batch().column("TextDocument:text").to_pylist()[0][0])
    assert spec["task"] == "sort" and spec["camera"]["noise_sigma"] == 8.0


@pytest.mark.parametrize(
    ("argv", "problem"),
    [
        (["--task", "clean", "--seed", "-1"], "--seed"),
        (["--task", "clean", "--seed", "0", "--objects", "11"], "--objects"),
        (["--task", "clean", "--seed", "0", "--objects", "0"], "--objects"),
        (["--task", "clean", "--seed", "0", "--noise", "65"], "--noise"),
        (["--task", "fold", "--seed", "0"], "--task"),
        (["--task", "clean"], "--seed"),
        (["--seed", "0"], "--task"),
        (["--task", "clean", "--seed", "x"], "--seed"),
        (["--task", "clean", "--seed", "0", "--scene", "missing.toml"], "--scene"),
        (["--task", "clean", "--seed", "0", "--report", "nodir/r.json"], "nodir"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, problem, tmp_path: Path,
                                           capsys: pytest.CaptureFixture,
                                           monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(capsys, "demo", *argv, "--out", "demo.rrd")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and problem in err, err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", ["demo.txt", "nodir/demo.rrd"])
def test_bad_out_path_exit_2(out: str, tmp_path: Path, capsys: pytest.CaptureFixture,
                             monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "demo", "--task", "clean", "--seed", "0", "--out", out)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--out" in err
    assert list(tmp_path.iterdir()) == []


def overlapping_scene() -> dict:
    data = json.loads(generate_scene("clean", 0, 2).to_json())
    data["objects"][1]["x_m"] = data["objects"][0]["x_m"] + 0.01
    return data


@pytest.mark.parametrize(
    ("name", "text", "problem"),
    [
        ("overlap.json", json.dumps(overlapping_scene()), "overlap"),
        ("broken.toml", "task = [", "not valid toml"),
        ("colour.json", json.dumps({**overlapping_scene(), "objects": [
            {**overlapping_scene()["objects"][0], "colour": "plaid"}]}), "plaid"),
    ],
)
def test_bad_scene_file_exit_2_naming_the_problem(name, text, problem, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture):
    scene = tmp_path / name
    scene.write_text(text)
    out, report = tmp_path / "demo.rrd", tmp_path / "demo.json"
    code, _, err = run(capsys, "demo", "--scene", str(scene), "--seed", "0",
                       "--out", str(out), "--report", str(report))
    assert code == 2
    assert err.startswith("imitate: error:") and problem in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists() and not report.exists()
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_rerun_off_fails_the_demo(tmp_path: Path, capsys: pytest.CaptureFixture,
                                  monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("RERUN", "off")
    out, report = tmp_path / "demo.rrd", tmp_path / "demo.json"
    code, _, err = run(capsys, "demo", "--task", "clean", "--seed", "0", "--objects", "1",
                       "--out", str(out), "--report", str(report))
    assert code == 2 and "RERUN=off" in err
    assert list(tmp_path.iterdir()) == []


def test_bench_json_quick(capsys: pytest.CaptureFixture, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    code, stdout, err = run(capsys, "bench", "--json", "--quick")
    assert code == 0, err
    figures = json.loads(stdout)
    for key in ("sim_render_fps", "sim_render_truth_fps", "perception_fps",
                "perception_learned_fps"):
        assert figures[key] > 0, key
    for key in ("astar_seconds", "learn_iteration_seconds"):
        assert 0 < figures[key] < 600, key
    assert list(tmp_path.glob("imitate/internal-models/*.npz")), "the model went to the cache"


def test_no_subcommand_is_a_usage_error(capsys: pytest.CaptureFixture):
    code, _, err = run(capsys)
    assert code == 2 and "imitate: error:" in err


def subcommand_parsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def test_every_option_of_every_subcommand_has_help():
    parsers = subcommand_parsers()
    assert len(parsers) == len(COMMANDS)
    missing = [f"{name} {action.option_strings or action.dest}"
               for name, p in parsers.items() for action in p._actions
               if not action.help or action.help == argparse.SUPPRESS]
    assert missing == []


PIPELINE = ("demo", "learn", "behaviours", "run", "model")  # options alike in name and meaning


def stated_default(action: argparse.Action) -> str | None:
    """The default an option's help states ("default X" up to a comma, semicolon or bracket)."""
    found = re.search(r"default ([^;,)\s]+)", action.help or "")
    return None if action.required or found is None else found.group(1)


def test_help_names_defaults_that_differ_across_commands():
    """An option whose default differs between subcommands names the others in its help."""
    parsers = subcommand_parsers()
    stated: dict[str, dict[str, tuple[str, str]]] = {}
    for name in PIPELINE:
        for action in parsers[name]._actions:
            default = stated_default(action)
            for option in action.option_strings if default is not None else ():
                stated.setdefault(option, {})[name] = (default, action.help)
    differing = {option: by_command for option, by_command in stated.items()
                 if len({default for default, _ in by_command.values()}) > 1}
    assert {"--iterations", "--demos", "--episodes", "--objects"} <= set(differing)
    for option, by_command in differing.items():
        for name, (default, help_text) in by_command.items():
            others = [other for other, (d, _) in by_command.items() if d != default]
            assert all(other in help_text for other in others), (
                f"imitate {name} {option}: help does not say that {others} differ")


def test_version(capsys: pytest.CaptureFixture):
    code, stdout, _ = run(capsys, "--version")
    assert code == 0
    assert stdout.strip() == f"imitate {importlib.metadata.version('imitate-sandbox')}"
