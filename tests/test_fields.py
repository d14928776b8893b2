"""Field rules: one table per spec and config, read by the checker, the command line and the
scene-file schema; the commented example scene loads."""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import ClassVar

import pytest

from behaviours.run import BehaviourConfig
from behaviours.sarsa import SarsaConfig
from correspond.config import InternalModelConfig, LearnConfig
from imitate.args import config_option
from imitate.story import StoryConfig
from observe.fluents import FluentConfig
from observe.learned import TrainConfig
from observe.segment import SegmentConfig
from observe.track import TrackConfig
from world.engine import EngineConfig
from world.fields import FieldError, Rule, check_fields, kinds_of
from world.generate import generate_scene
from world.physics import Physics
from world.spec import (
    PARTS,
    ArenaSpec,
    CameraConfig,
    HandSpec,
    PhysicsConfig,
    PusherSpec,
    load_scene,
    scene_from_dict,
)

ROOT = Path(__file__).parents[1]
CONFIGS = (LearnConfig, InternalModelConfig, TrackConfig, FluentConfig, SegmentConfig,
           SarsaConfig, BehaviourConfig, StoryConfig, PhysicsConfig, EngineConfig, TrainConfig)


def validate(config: object) -> None:
    config.validate(ArenaSpec()) if isinstance(config, CameraConfig) else config.validate()


@pytest.mark.parametrize("cls", [*CONFIGS, CameraConfig], ids=lambda c: c.__name__)
def test_every_field_of_every_config_is_checked(cls):
    """Defaults pass; a string in any field (a number in a free string field) is rejected
    naming that field (so no field is left out of a table: the checker refuses a table that
    does not match the fields)."""
    validate(cls())
    for f in fields(cls):
        rule = getattr(cls, "FIELDS", {}).get(f.name, Rule(name=True))
        free = kinds_of(cls)[f.name].base is str and not (rule.choices or rule.name)
        bad = 1 if free else "x"
        with pytest.raises(FieldError) as info:
            validate(replace(cls(), **{f.name: bad}))
        assert f"{f.name}={bad!r}" in str(info.value)


def bad_values(cls: type) -> list[tuple[str, object]]:
    """(field, value) pairs the field's rule refuses: just past each bound, NaN for a number,
    an unknown word for a choice."""
    out = []
    for name, rule in cls.FIELDS.items():
        base = kinds_of(cls)[name].base
        if base in (int, float) and rule.lo is not None:
            out.append((name, rule.lo if rule.open_lo else rule.lo - 1))
            if rule.hi is not None:
                out.append((name, rule.hi + 1))
        if base is float:
            out.append((name, float("nan")))
        if rule.choices:
            out.append((name, "nope"))
    return out


@pytest.mark.parametrize(("cls", "name", "value"), [
    (cls, name, value) for cls in (SarsaConfig, EngineConfig, TrainConfig)
    for name, value in bad_values(cls)], ids=str)
def test_a_value_outside_a_fields_rule_is_refused_naming_field_value_and_range(cls, name, value):
    with pytest.raises(FieldError) as info:
        replace(cls(), **{name: value}).validate()
    message = str(info.value)
    assert message.startswith(f"{cls.__name__}.{name}=")
    rule = cls.FIELDS[name]
    assert (rule.interval() if rule.lo is not None else ", ".join(rule.choices)) in message


def test_a_table_that_misses_a_field_is_a_programming_error():
    @dataclass(frozen=True)
    class Two:
        a: int = 1
        b: float = 0.5
        FIELDS: ClassVar = {"a": Rule(0, 2)}

    with pytest.raises(TypeError, match="do not match its fields"):
        check_fields(Two())


def test_numbers_integers_booleans_and_bounds():
    @dataclass(frozen=True)
    class Rec:
        count: int = 1
        size_m: float = 0.5
        FIELDS: ClassVar = {"count": Rule(1, 10), "size_m": Rule(0.0, 1.0, "m", open_lo=True)}

    check_fields(Rec(count=10, size_m=1))  # an integer where a float belongs is fine
    for bad, says in [(Rec(count=True), "Rec.count=true is a boolean, not a number"),
                      (Rec(count=2.0), "Rec.count=2.0 is not an integer"),
                      (Rec(size_m=0.0), "Rec.size_m=0.0 is outside (0, 1] m; use e.g. 0.5"),
                      (Rec(size_m=float("-inf")), "Rec.size_m=-inf is not a finite number"),
                      (Rec(size_m=10**5000), "Rec.size_m=~1e5000 is outside (0, 1] m")]:
        with pytest.raises(FieldError) as info:
            check_fields(bad)
        assert str(info.value).startswith(says)


@pytest.mark.parametrize(("config", "name", "option"), [
    (InternalModelConfig, "n_locations", "correspond.config.InternalModelConfig"),
    (LearnConfig, "iterations", "correspond.config.LearnConfig"),
    (CameraConfig, "noise_sigma", "world.spec.CameraConfig"),
    (EngineConfig, "workers", "world.engine.EngineConfig"),
    (TrainConfig, "episodes", "observe.learned.TrainConfig"),
    (TrainConfig, "steps", "observe.learned.TrainConfig"),
])
def test_options_read_their_range_from_the_config(config, name, option):
    rule = config.FIELDS[name]
    parse = config_option(option, name)
    assert parse(str(rule.lo)) == rule.lo and parse(str(rule.hi)) == rule.hi
    for outside in (rule.lo - 1, rule.hi + 1):
        with pytest.raises(argparse.ArgumentTypeError, match=r"is outside \["):
            parse(str(outside))


def test_options_of_behaviour_configs_go_through_their_validate():
    parse = config_option("behaviours.run.BehaviourConfig", "n_unseen")
    assert parse("0") == 0 and parse("100") == 100
    with pytest.raises(argparse.ArgumentTypeError, match=r"^101 is outside \[0, 100\]$"):
        parse("101")
    with pytest.raises(argparse.ArgumentTypeError, match="'ten' is not an integer"):
        parse("ten")


def test_integers_where_numbers_belong_load_and_keep_their_json(tmp_path: Path):
    data = json.loads(generate_scene("clean", 0, 1).to_json())
    data["objects"][0]["mass_kg"] = 1
    data["camera"]["noise_sigma"] = 0
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    spec = load_scene(path)
    assert spec.objects[0].mass_kg == 1 and json.loads(spec.to_json()) == data


def test_the_example_scene_loads_runs_and_its_tables_hold_the_defaults():
    spec = load_scene(ROOT / "docs" / "scene-example.toml")
    assert (spec.task, len(spec.bins), len(spec.objects)) == ("sort", 2, 3)
    assert (spec.arena, spec.pusher, spec.hand, spec.physics) == (
        ArenaSpec(), PusherSpec(), HandSpec(), PhysicsConfig())
    assert spec.camera == CameraConfig()
    for agent in ("hand", "pusher"):
        physics = Physics(spec, agent)
        for _ in range(3):
            physics.step_frame()
    assert scene_from_dict(json.loads(spec.to_json())) == spec


def test_the_scene_schema_document_matches_the_tables():
    path = ROOT / "docs" / "scene_schema.py"
    module_spec = importlib.util.spec_from_file_location("scene_schema", path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    text = module.render()
    assert (ROOT / "docs" / "scene-schema.md").read_text() == text, (
        "docs/scene-schema.md is out of date: run python docs/scene_schema.py")
    for cls in PARTS.values():
        for f in fields(cls):
            assert f"| `{f.name}` |" in text
    assert "| `mass_kg` | number | kg | [0.01, 10] | `0.3` | mass |" in text
