"""The internal model at scale: the same model whatever the workers, reuse checked against
direct simulation, dense grids refused up front, and `imitate model` end to end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from correspond.config import InternalModelConfig
from correspond.internal_model import (
    Simulator,
    _jitters,
    build_internal_model,
    check_locations,
    floor_locations,
    max_locations,
    verify_model,
)
from correspond.presets import PRESETS, layout_of
from imitate.cli import main
from world.controllers import pusher_push
from world.engine import Engine, EngineConfig
from world.errors import ImitateError, SceneError
from world.generate import generate_scene
from world.physics import Physics
from world.spec import BinSpec, ObjectSpec, PusherSpec, SceneSpec

IMITATE = [sys.executable, "-m", "imitate.cli"]


def two_item_scene() -> SceneSpec:
    return SceneSpec(
        task="clean",
        bins=(BinSpec("bin_red", "red", 0.6), BinSpec("bin_blue", "blue", 3.4)),
        objects=(ObjectSpec("ball", "ball", "blue", 1.4, 0.8805, 0.16),
                 ObjectSpec("block", "block", "red", 2.7, 0.8705, 0.14)),
        pusher=PusherSpec(x_m=2.0),
    ).validate()


def reference_frame(ph: Physics) -> None:
    """One frame through pymunk's public API alone, rolling resistance over all items at
    once: what `Physics.step_frame` computes by its faster calls."""
    p = ph.spec.pusher
    for _ in range(ph.substeps):
        err = ph.pusher_speed_cmd_mps - ph.pusher_body.velocity.x
        force = max(-p.max_force_n, min(p.max_force_n, p.mass_kg * err / 0.05))
        ph.pusher_body.apply_force_at_local_point((force, 0.0))
        ph.space.step(ph.dt_s)
    ph._read_state()
    cfg, rows = ph.spec.physics, ph.state_rows()
    dv = cfg.rolling_resistance * cfg.gravity_mps2 * cfg.frame_period_s
    speed = np.hypot(rows[:, 3], rows[:, 4])
    supported = ph.touching[:, 0] + ph.touching[:, 3:].sum(axis=1) > 0
    for i in np.flatnonzero(ph.is_ball & supported & (np.abs(rows[:, 4]) < 0.2)
                            & (speed > 1e-3)):
        rows[i, 3:6] *= max(0.0, speed[i] - dv) / speed[i]
        ph.bodies[i].velocity = (float(rows[i, 3]), float(rows[i, 4]))
        ph.bodies[i].angular_velocity = float(rows[i, 5])
    ph.frame += 1


def test_trial_physics_moves_exactly_as_pymunks_public_api_does():
    spec = two_item_scene()  # the cart pushes the ball (rolling) into the block, then a pit
    worlds = [Physics(spec, "pusher"), Physics(spec, "pusher", truth=False),
              Physics(spec, "pusher")]
    scripts = [pusher_push(w, 0, -1, 0.9) for w in worlds]
    rolled = 0
    for frame in range(240):
        for script in scripts:
            next(script, None)
        worlds[0].step_frame()
        worlds[1].step_frame()
        reference_frame(worlds[2])
        rolled += bool(np.abs(worlds[2].v_mps[0]).max() > 0.05)
        for w in worlds[:2]:
            assert w.state_rows().tobytes() == worlds[2].state_rows().tobytes(), frame
            assert w.pusher_body.position == worlds[2].pusher_body.position, frame
    assert rolled > 20, "the ball must roll for the comparison to mean something"
    assert worlds[0].events and not worlds[1].events


def test_the_model_is_the_same_whatever_the_number_of_workers():
    spec, config = two_item_scene(), InternalModelConfig(n_locations=8, trials=2)
    models = []
    for workers in (1, 2):
        with Engine(EngineConfig(workers=workers)):
            models.append(build_internal_model(spec, config, np.random.default_rng(5)))
    a, b = models
    assert a.n_states >= 20, "the layout must give the workers something to share"
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.successors, b.successors)
    assert np.array_equal(a.probabilities, b.probabilities)
    assert a.simulations == b.simulations


def test_perturbed_trials_are_drawn_from_the_key_not_from_the_order():
    config = InternalModelConfig(trials=3)
    key_a, key_b = (1, 0.8, 4, ((0, 2),)), (1, 0.8, 4, ((0, 3),))
    a = _jitters(7, key_a, config, 2)
    assert a.shape == (3, 3) and not a[0].any() and a[1:].all()
    _jitters(7, key_b, config, 2)  # drawing for another key first changes nothing
    assert np.array_equal(_jitters(7, key_a, config, 2), a)
    assert not np.array_equal(_jitters(7, key_b, config, 2), a)
    assert not np.array_equal(_jitters(8, key_a, config, 2), a)


def test_ray_tasks_build_the_same_model_as_local_workers():
    pytest.importorskip("ray")
    spec, config = two_item_scene(), InternalModelConfig(n_locations=5)
    local = build_internal_model(spec, config, np.random.default_rng(2))
    with Engine(EngineConfig(engine="ray", workers=2)):
        remote = build_internal_model(spec, config, np.random.default_rng(2))
    assert np.array_equal(local.states, remote.states)
    assert np.array_equal(local.successors, remote.successors)


@pytest.fixture(scope="module")
def three_items():
    spec = generate_scene("clean", 1, 3, for_pusher=True)
    config = InternalModelConfig(n_locations=8)
    return spec, config, build_internal_model(spec, config, np.random.default_rng(1))


def test_reused_outcomes_are_what_direct_simulation_gives(three_items):
    spec, config, model = three_items
    pairs = model.successors.size
    assert pairs >= 1000
    assert model.simulations < pairs, "outcomes are reused"
    check = verify_model(spec, config, model, 1000, np.random.default_rng(0))
    assert check.pairs == 1000
    assert check.mismatches == ()


def test_verification_finds_a_wrong_stored_outcome(three_items):
    spec, config, model = three_items
    wrong = model.successors.copy()
    wrong[:, 0] = (wrong[:, 0] + 1) % model.n_states  # every move_0 now lands elsewhere
    broken = replace(model, successors=wrong)
    check = verify_model(spec, config, broken, model.n_states * 3, np.random.default_rng(0))
    assert check.mismatches and all(a == "move_0" for _, a, _, _ in check.mismatches)


def test_a_grid_too_dense_for_the_items_is_refused_with_the_largest_that_fits():
    spec = generate_scene("clean", 0, 3, for_pusher=True)
    fits = max_locations(spec)
    with pytest.raises(ImitateError, match=f"use at most {fits} locations"):
        check_locations(spec, fits + 1)
    check_locations(spec, fits)
    sim = Simulator(spec, floor_locations(spec, fits))
    big = np.argsort([-o.bound_radius_m for o in spec.objects])
    for left in range(fits - 1):  # the two largest items side by side, anywhere on the floor
        places = [sim.n_loc] * len(spec.objects)  # the rest in the bin
        places[big[0]], places[big[1]] = left, left + 1
        sim.scene_at((0, *places), np.zeros(len(spec.objects) + 1)).validate()


def test_the_thesis_preset_fits_its_grid_for_many_seeds():
    preset = PRESETS["thesis"]
    for seed in range(20):
        spec, config = layout_of("clean", seed, "thesis", None, None)
        assert config.n_locations == preset.n_locations <= max_locations(spec)
        assert len(spec.objects) == preset.n_objects
        cart = spec.pusher.x_m
        assert sum(o.x_m < cart for o in spec.objects) == preset.n_objects // 2


def test_the_thesis_preset_places_its_blocks_at_fixed_offsets_and_seeds_draw_the_rest():
    settings = PRESETS["thesis"].settings
    specs = [layout_of("clean", seed, "thesis", None, None)[0] for seed in range(5)]
    for spec in specs:
        offsets = tuple(round(o.x_m - spec.pusher.x_m, 3) for o in spec.objects)
        assert offsets == settings.items_at_m
        assert {o.shape for o in spec.objects} == {settings.shape}
    drawn = {tuple((o.colour, o.size_m, o.mass_kg, o.friction) for o in s.objects) for s in specs}
    assert len(drawn) == len(specs)


def test_every_thesis_seed_starts_its_blocks_on_the_same_grid_places():
    """What keeps the preset's count steady across seeds: the same start places and the same
    places clear of the pits (the cart on one of the two middle locations)."""
    seen = set()
    for seed in range(10):
        spec, config = layout_of("clean", seed, "thesis", None, None)
        sim = Simulator(spec, floor_locations(spec, config.n_locations))
        cart, *places = sim.snap(Physics(spec, "pusher"))
        seen.add((tuple(places), tuple(sim.item_ok.tolist())))
        assert cart in (config.n_locations // 2 - 1, config.n_locations // 2)
    assert len(seen) == 1


def test_fixed_offsets_must_name_every_item_and_leave_the_cart_room():
    settings = replace(PRESETS["thesis"].settings, items_at_m=(-1.0, 1.0))
    with pytest.raises(SceneError, match="places 2 items at fixed offsets"):
        generate_scene("clean", 0, 3, for_pusher=True, settings=settings)
    under_the_cart = replace(settings, items_at_m=(-1.0, 0.2))
    with pytest.raises(SceneError, match="could not place 2 objects"):
        generate_scene("clean", 0, 2, for_pusher=True, settings=under_the_cart)


def run_model(tmp_path: Path, *args: str) -> tuple[int, dict]:
    report = tmp_path / "model.json"
    report.unlink(missing_ok=True)
    code = main(["model", "--task", "clean", "--seed", "0", "--cache", str(tmp_path / "c"),
                 "--report", str(report), *args])
    return code, (json.loads(report.read_text()) if report.exists() else {})


def test_imitate_model_builds_verifies_and_then_loads_from_the_cache(tmp_path, capsys):
    code, report = run_model(tmp_path, "--objects", "1", "--locations", "6",
                                "--workers", "2", "--verify", "30")
    assert code == 0
    for key in ("internal_states", "actions", "simulations", "seconds", "workers",
                "verified_pairs", "mismatches"):
        assert key in report
    assert report["actions"] == 6 + 4 and report["workers"] == 2 and report["built"]
    assert report["verified_pairs"] == 30 and report["mismatches"] == 0
    out = capsys.readouterr().out
    assert f"{report['internal_states']:,} x 10 actions" in out
    code, again = run_model(tmp_path, "--objects", "1", "--locations", "6")
    assert code == 0 and not again["built"]
    assert again["internal_states"] == report["internal_states"]


@pytest.mark.parametrize("args, message", [
    (["--objects", "3", "--locations", "16"], "use at most"),
    (["--preset", "thesis", "--objects", "3"], "leave out --objects"),
    (["--workers", "0"], "--workers"),
    (["--preset", "galaxy"], "galaxy"),
])
def test_imitate_model_refuses_bad_input_in_one_line(tmp_path, capsys, args, message):
    code, report = run_model(tmp_path, *args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and report == {}
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "c").exists()


def test_a_ray_address_that_does_not_answer_is_one_line(tmp_path, capsys):
    pytest.importorskip("ray")
    code, report = run_model(tmp_path, "--engine", "ray", "--ray-address", "127.0.0.1:1")
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and report == {} and len(err) == 1 and "127.0.0.1:1" in err[0]


def worker_pids(parent: int) -> list[int]:
    """The spawned worker processes of `parent` (not its resource tracker)."""
    pids = []
    for task in Path(f"/proc/{parent}/task").iterdir():
        for pid in (task / "children").read_text().split():
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            if b"spawn_main" in cmdline:
                pids.append(int(pid))
    return pids


def test_a_worker_killed_mid_build_fails_cleanly_and_a_rerun_completes(tmp_path):
    cache = tmp_path / "cache"
    args = [*IMITATE, "model", "--task", "clean", "--seed", "1", "--objects", "3",
            "--locations", "8", "--workers", "2", "--cache", str(cache)]
    env = {**os.environ, "COLUMNS": "200"}
    proc = subprocess.Popen([*args, "--report", str(tmp_path / "a.json")], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (pids := worker_pids(proc.pid)) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    os.kill(pids[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "worker process died" in lines[0]
    assert not list(cache.glob("**/*.npz")), "nothing of the broken build is cached"
    assert not (tmp_path / "a.json").exists()
    done = subprocess.run([*args, "--report", str(tmp_path / "b.json")], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "b.json").read_text())["built"]
    assert len(list(cache.glob("**/*.npz"))) == 1
