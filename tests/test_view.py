"""`imitate view FILE`: errors for a bad file, instructions without a display, else the viewer."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from imitate import cmd_view
from imitate.cli import main

RECORDING = Path(__file__).resolve().parents[1] / "recordings" / "sort_seed9.rrd"


class NoLaunch:
    """Records what would be started instead of opening a window."""

    def __init__(self) -> None:
        self.commands: list[list[str]] = []

    def __call__(self, command, **kwargs):
        self.commands.append(list(command))
        return None


@pytest.fixture
def launches(monkeypatch: pytest.MonkeyPatch) -> NoLaunch:
    spy = NoLaunch()
    monkeypatch.setattr(subprocess, "Popen", spy)
    return spy


def _no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in cmd_view.DISPLAY_VARS:
        monkeypatch.delenv(name, raising=False)


@pytest.mark.parametrize("name", ["missing.rrd", "notes.txt"])
def test_bad_file_is_one_line_and_exit_2(tmp_path: Path, capsys, launches, name):
    path = tmp_path / name
    if path.suffix != ".rrd":
        path.write_text("not a recording")
    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("imitate: error:") and str(path) in err
    assert launches.commands == []


def test_without_display_prints_how_to_open_and_starts_nothing(monkeypatch, capsys, launches):
    _no_display(monkeypatch)
    assert main(["view", str(RECORDING)]) == 0
    out = capsys.readouterr().out
    assert f"rerun {RECORDING}" in out
    assert f"rerun --web-viewer {RECORDING}" in out
    assert f"http://localhost:{cmd_view.WEB_VIEWER_PORT}" in out
    assert launches.commands == []


@pytest.mark.parametrize("var", cmd_view.DISPLAY_VARS)
def test_with_display_starts_the_venv_viewer_on_the_file(monkeypatch, capsys, launches, var):
    _no_display(monkeypatch)
    monkeypatch.setenv(var, ":99" if var == "DISPLAY" else "wayland-0")
    assert main(["view", str(RECORDING)]) == 0
    assert launches.commands == [[str(Path(sys.executable).with_name("rerun")),
                                  "--detach-process", str(RECORDING)]]
    assert str(RECORDING) in capsys.readouterr().out


def test_the_printed_web_viewer_flag_exists():
    done = subprocess.run([cmd_view.rerun_executable(), "--help"], capture_output=True,
                          text=True, check=True)
    assert "--web-viewer" in done.stdout and "--detach-process" in done.stdout
