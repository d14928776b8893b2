"""`imitate demo` arguments for pusher layouts and matching: bad combinations fail in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from imitate.cli import main
from world.generate import generate_scene


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        (["--task", "clean", "--iterations", "5"], "--iterations applies to --match"),
        (["--task", "clean", "--match", "--iterations", "0"], "--iterations"),
        (["--task", "clean", "--match", "--locations", "2"], "--locations"),
        (["--scene", "scene.json", "--for-pusher"], "--for-pusher applies to generated scenes"),
    ],
)
def test_bad_match_arguments_exit_2_with_one_line(extra, problem, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture,
                                                 monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    Path("scene.json").write_text(generate_scene("sort", 5, 1).to_json())
    code = main(["demo", "--seed", "0", *extra, "--out", "demo.rrd"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and problem in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.json"]
