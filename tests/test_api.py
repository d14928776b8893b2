"""The stage packages' public API: what `__all__` names resolves, importing a package stays
light, and the README's Python API example runs as written."""

from __future__ import annotations

import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
from rerun.chunk import RrdReader

PACKAGES = ("world", "observe", "correspond", "behaviours", "imitate")
HEAVY = ("torch", "rerun", "cv2", "pymunk", "numpy", "scipy")
README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("name", PACKAGES)
def test_every_public_name_resolves_and_none_hides_a_module(name: str):
    package = importlib.import_module(name)
    assert package.__all__, f"{name} declares no public API"
    for public in package.__all__:
        value = getattr(package, public)
        assert not isinstance(value, ModuleType), f"{name}.{public} is a module"
        assert importlib.util.find_spec(f"{name}.{public}") is None, (
            f"{name}.{public} is also a submodule: the two would shadow each other")
    with pytest.raises(AttributeError, match="no_such_name"):
        package.no_such_name  # noqa: B018
    assert set(package.__all__) <= set(dir(package))


def test_importing_the_packages_loads_no_heavy_library():
    code = (f"import sys; import {', '.join(PACKAGES)}; "
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def readme_python_api() -> str:
    text = README.read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    return block


def test_readme_python_api_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                capsys: pytest.CaptureFixture):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    exec(compile(readme_python_api(), str(README), "exec"), {"__name__": "readme"})
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("True (0,)")  # the hand succeeded; one track
    assert printed[-1] == "True"  # the pusher succeeded
    frames = sum(c.num_rows for c in RrdReader(tmp_path / "demo.rrd").store().stream()
                 if c.entity_path == "/camera/image")
    assert frames > 30
    assert list((tmp_path / "cache").glob("imitate/internal-models/*.npz"))
