"""The Gymnasium environments (imitate.envs): Gymnasium's own checker over every id, observation
mode and action type; determinism; the world's pieces behind the API (layouts, state vector,
frames, reward, labels, primitives, grasp); vector environments; bad input."""

from __future__ import annotations

import importlib.util
import inspect
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env, data_equivalence

import imitate.envs
from correspond.internal_model import SETTLE_SPEED_MPS, action_names
from imitate.bench import run_benchmarks
from imitate.envs.core import config_rules
from world.controllers import pusher_push
from world.demonstrator import run_demonstration
from world.generate import generate_scene
from world.physics import NO_PRIMITIVE
from world.render import Renderer
from world.state import state_names, state_vector
from world.tasks import task_named
from world.vocabulary import Behaviour

MATRIX = [
    ("imitate/Pusher-v0", action_type, obs_type)
    for action_type in ("continuous", "primitives")
    for obs_type in ("pixels", "state", "pixels_state")
] + [("imitate/Hand-v0", "velocity_grasp", obs_type)
     for obs_type in ("pixels", "state", "pixels_state")]
# What the checker says about every environment here, by design: positions and velocities have
# no finite bounds, and actions are in SI units (m/s), not normalised to [-1, 1].
KNOWN_WARNINGS = ("minimum value is -infinity", "maximum value is infinity",
                  "symmetric and normalized space")


def make(env_id: str = "imitate/Pusher-v0", **kwargs) -> gym.Env:
    return gym.make(env_id, **kwargs)


def rollout(env: gym.Env, seed: int, actions: list) -> list:
    """Everything the environment returns for `actions` from reset(seed)."""
    out = [env.reset(seed=seed)]
    for a in actions:
        out.append(env.step(a))
    return out


@pytest.mark.parametrize(("env_id", "action_type", "obs_type"), MATRIX)
def test_gymnasium_checker_passes(env_id, action_type, obs_type):
    env = make(env_id, action_type=action_type, obs_type=obs_type, render_mode="rgb_array",
               objects=2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    unexpected = [str(w.message) for w in caught
                  if not any(k in str(w.message) for k in KNOWN_WARNINGS)]
    assert unexpected == []
    assert env.unwrapped.render().shape == (250, 400, 3)


def test_ids_register_on_import_and_through_the_module_prefix():
    assert set(imitate.envs.ENV_IDS) <= set(gym.registry)
    code = ("import gymnasium as gym; "
            "env = gym.make('imitate.envs:imitate/Pusher-v0', obs_type='state'); "
            "print(env.reset(seed=0)[0].shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "(16,)"


def test_spaces_follow_the_arguments():
    env = make(obs_type="pixels_state", objects=3, action_type="primitives", locations=6)
    assert env.observation_space["pixels"].shape == (250, 400, 3)
    assert env.observation_space["state"].shape == (4 + 6 * 3,)
    assert env.action_space == gym.spaces.Discrete(10)
    assert env.unwrapped.action_names == action_names(6)
    continuous = make(action_type="continuous")
    assert continuous.action_space.shape == (1,)
    assert continuous.action_space.high[0] == pytest.approx(1.2)
    hand = make("imitate/Hand-v0", obs_type="state", objects=10)
    assert hand.action_space.shape == (3,) and hand.observation_space.shape == (64,)
    np.testing.assert_allclose(hand.action_space.low, [-2.5, -2.5, 0.0])


def test_same_seed_and_actions_give_the_same_bytes_and_another_seed_does_not():
    rng = np.random.default_rng(0)
    speeds = [np.array([v], np.float32) for v in rng.uniform(-1.2, 1.2, 40)]
    kwargs = {"obs_type": "pixels_state", "labels": True}
    first = rollout(make(**kwargs), 7, speeds)
    again = rollout(make(**kwargs), 7, speeds)
    assert data_equivalence(first, again, exact=True)
    other = rollout(make(**kwargs), 8, speeds)
    assert not data_equivalence(first, other)
    hand = [np.array([1.0, -1.5, 0.0], np.float32)] * 20
    assert data_equivalence(rollout(make("imitate/Hand-v0"), 3, hand),
                            rollout(make("imitate/Hand-v0"), 3, hand), exact=True)
    pushes = [10, 11, 13, 3]
    assert data_equivalence(rollout(make(action_type="primitives"), 4, pushes),
                            rollout(make(action_type="primitives"), 4, pushes), exact=True)


def test_reset_seed_is_the_scene_generators_layout():
    pusher, hand = make(objects=3), make("imitate/Hand-v0", objects=4, task="sort")
    pusher.reset(seed=11)
    hand.reset(seed=11)
    assert pusher.unwrapped.scene == generate_scene("clean", 11, 3, for_pusher=True)
    assert hand.unwrapped.scene == generate_scene("sort", 11, 4)
    drawn = make(objects=3)
    drawn.reset(seed=5)
    first = drawn.unwrapped.scene
    drawn.reset()
    assert drawn.unwrapped.scene != first, "without a seed the next layout is a new one"


def test_reset_takes_a_scene_and_checks_it_fits():
    scene = generate_scene("clean", 2, 2, for_pusher=True)
    env = make(obs_type="state")
    state, _ = env.reset(options={"scene": scene})
    assert env.unwrapped.scene == scene
    assert state[4] == np.float32(scene.objects[0].x_m)
    with pytest.raises(ValueError, match=r"3 objects.*objects=3"):
        env.reset(options={"scene": generate_scene("clean", 2, 3, for_pusher=True)})
    with pytest.raises(ValueError, match=r"task 'sort'.*task='sort'"):
        env.reset(options={"scene": generate_scene("sort", 2, 2, for_pusher=True)})
    with pytest.raises(ValueError, match="not a SceneSpec"):
        env.reset(options={"scene": scene.to_dict()})
    with pytest.raises(ValueError, match=r"\['layout'\] are unknown; valid keys are \['scene'\]"):
        env.reset(options={"layout": scene})
    with pytest.raises(ValueError, match="400x250 px"):
        make().reset(options={"scene": scene.with_camera(width_px=320, height_px=200)})


def test_observations_are_world_state_and_the_renderers_frame():
    env = make(obs_type="pixels_state", objects=2)
    obs, _ = env.reset(seed=1)
    for _ in range(15):
        obs, *_ = env.step(np.array([0.8], np.float32))
    physics = env.unwrapped.physics
    np.testing.assert_array_equal(obs["state"], state_vector(physics).astype(np.float32))
    assert env.unwrapped.state_names == state_names(env.unwrapped.scene, "pusher")
    assert len(env.unwrapped.state_names) == obs["state"].shape[0]
    frame, _ = Renderer(env.unwrapped.scene).render(physics, with_mask=False)
    np.testing.assert_array_equal(obs["pixels"], frame)
    noisy_scene = env.unwrapped.scene.with_camera(noise_sigma=8.0)
    noisy = [make().reset(seed=0, options={"scene": noisy_scene})[0] for _ in range(2)]
    assert not np.array_equal(noisy[0], frame) and np.array_equal(noisy[0], noisy[1])


def test_the_hand_replays_a_demonstration_frame_for_frame_with_its_labels():
    """The scripted demonstrator's commands, replayed as actions: the same frames, bit for bit,
    and the same behaviour labels as the demonstration's ground truth."""
    spec = generate_scene("clean", 0, 2)
    episode = run_demonstration(spec, 0)
    truth = episode.truth
    env = make("imitate/Hand-v0", objects=2, labels=True)
    obs, info = env.reset(seed=0)
    assert np.array_equal(obs, episode.frames[0]) and np.array_equal(info["labels"],
                                                                     truth.label[0])
    for t in range(1, episode.n_frames):
        vx, vy = truth.agent_v_mps[t]
        obs, reward, terminated, truncated, info = env.step(
            np.array([vx, vy, float(truth.grasped[t].any())]))
        assert np.array_equal(obs, episode.frames[t]), t
        assert np.array_equal(info["labels"], truth.label[t]), t
        assert reward == task_named("clean").reward(spec, truth.xy_m[t, :, 0],
                                                    truth.bin_index[t])
    assert terminated and info["success"] and not truncated
    assert Behaviour.carried in truth.label and Behaviour.in_bin in info["labels"]


def test_reward_and_termination_are_the_tasks():
    """The scripted pusher's commands as continuous actions: the reward is the task's every
    step, rises to 0, and the episode terminates when every item is in a bin."""
    env = make(obs_type="state", objects=1)
    env.reset(seed=3)
    physics = env.unwrapped.physics
    cart, item = physics.pusher_body.position.x, physics.xy_m[0, 0]
    script = pusher_push(physics, 0, 1 if item > cart else -1, 4.0)
    rewards = []
    for _ in script:
        _, reward, terminated, truncated, info = env.step(
            np.array([physics.pusher_speed_cmd_mps], np.float32))
        rewards.append(reward)
        bins = physics.bin_index(physics.xy_m)
        assert reward == task_named("clean").reward(env.unwrapped.scene, physics.xy_m[:, 0],
                                                    bins)
        assert info["success"] == terminated and np.array_equal(info["bins"], bins)
        if terminated:
            break
    assert terminated and not truncated and rewards[-1] == 0.0 and rewards[0] < 0.0
    assert info["bins"][0] >= 0


def test_a_primitive_runs_to_completion_and_settles_in_one_step():
    env = make(obs_type="state", objects=1, action_type="primitives")
    env.reset(seed=0)
    physics = env.unwrapped.physics
    seen = []
    step_frame = physics.step_frame

    def recording_step_frame():
        seen.append(physics.primitive_index)
        step_frame()

    physics.step_frame = recording_step_frame
    side = "right" if physics.xy_m[0, 0] > physics.pusher_body.position.x else "left"
    push = env.unwrapped.action_names.index(f"push_{side}_1")
    before = physics.xy_m[0, 0]
    _, _, _, _, info = env.step(push)
    assert info["primitive_ran"]
    moved = abs(physics.xy_m[0, 0] - before)
    assert moved > 0.5 * env.unwrapped.spacing_m or info["bins"][0] >= 0
    assert np.abs(physics.v_mps).max() < SETTLE_SPEED_MPS
    assert physics.primitive_index == NO_PRIMITIVE
    assert seen[0] == push and seen.count(push) > 10
    assert set(seen) <= {push, NO_PRIMITIVE}
    assert info["time_s"] == pytest.approx(len(seen) / 30)
    other = "left" if side == "right" else "right"
    frames = len(seen)
    _, _, _, _, info = env.step(env.unwrapped.action_names.index(f"push_{other}_2"))
    assert not info["primitive_ran"], "no item on that side: the primitive cannot run"
    assert len(seen) - frames <= 1


def test_the_hand_grasps_the_nearest_item_in_reach_and_lets_go():
    env = make("imitate/Hand-v0", objects=2, obs_type="state", labels=True)
    env.reset(seed=4)
    physics = env.unwrapped.physics
    scene = env.unwrapped.scene
    dt = scene.physics.frame_period_s
    target = physics.xy_m[1] + [0.0, scene.objects[1].radius_m + 0.04]

    def toward(xy, grasp):
        v = (np.asarray(xy) - physics.agent_xy_m()) / dt
        v *= min(1.0, 2.0 / max(np.hypot(*v), 1e-9))
        return np.array([v[0], v[1], grasp], np.float32)

    _, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0], np.float32))
    assert physics.grasped is None, "nothing in reach: the closed hand holds nothing"
    for _ in range(200):
        env.step(toward(target, 0.0))
    assert np.hypot(*(physics.agent_xy_m() - target)) < 0.01 and physics.grasped is None
    env.step(toward(target, 1.0))
    assert physics.grasped == 1
    for _ in range(30):
        _, _, _, _, info = env.step(np.array([0.0, 1.5, 1.0], np.float32))
    assert physics.xy_m[1, 1] > scene.objects[1].y_m + 0.5
    assert info["labels"][1] == Behaviour.carried
    env.step(np.array([0.0, 0.0, 0.2], np.float32))
    assert physics.grasped is None
    for _ in range(3):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0], np.float32))
    assert info["labels"][1] == Behaviour.falling


def test_the_hand_stays_in_the_arena_at_its_top_speed():
    env = make("imitate/Hand-v0", objects=1, obs_type="state")
    env.reset(seed=0)
    physics, scene = env.unwrapped.physics, env.unwrapped.scene
    for _ in range(60):
        env.step(np.array([-2.5, -2.5, 0.0], np.float32))
        assert np.hypot(*physics.agent_velocity_mps()) <= scene.hand.max_speed_mps + 1e-9
    x, y = physics.agent_xy_m()
    assert x == pytest.approx(scene.arena.inner_left_m + scene.hand.radius_m)
    assert y == pytest.approx(scene.arena.floor_y_m + scene.hand.radius_m)


def test_truncation_at_the_time_limit_and_at_max_episode_steps():
    env = make(obs_type="state", time_limit_s=0.5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[2:4] for _ in range(15)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    limited = make(obs_type="state", max_episode_steps=4)
    limited.reset(seed=0)
    assert [limited.step(np.zeros(1, np.float32))[3] for _ in range(4)] == [False] * 3 + [True]


def test_vector_environments_match_single_ones():
    kwargs = {"obs_type": "state", "objects": 2}
    envs = gym.make_vec("imitate/Pusher-v0", num_envs=4, vectorization_mode="async", **kwargs)
    try:
        obs, info = envs.reset(seed=[0, 1, 2, 3])
        actions = np.full((4, 1), 0.9, np.float32)
        for _ in range(10):
            obs, reward, terminated, truncated, info = envs.step(actions)
        assert obs.shape == (4, 16) and reward.shape == (4,) and info["bins"].shape == (4, 2)
    finally:
        envs.close()
    for i in range(4):
        single = rollout(make(**kwargs), i, [actions[i]] * 10)
        np.testing.assert_array_equal(obs[i], single[-1][0])
        assert reward[i] == single[-1][1]
    hands = gym.make_vec("imitate/Hand-v0", num_envs=2, vectorization_mode="async")
    try:
        pixels, _ = hands.reset(seed=0)
        assert pixels.shape == (2, 250, 400, 3) and pixels.dtype == np.uint8
    finally:
        hands.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"obs_type": "rgb"}, "obs_type='rgb' is unknown; choose one of pixels, state, pixels_state"),
    ({"action_type": "discrete"}, "action_type='discrete' is unknown; choose one of "
                                  "continuous, primitives"),
    ({"task": "tidy"}, "task='tidy' is unknown; choose one of clean, sort, throw, clear-left"),
    ({"objects": 7}, r"objects=7 is outside \[1, 6\]"),
    ({"objects": 0}, r"objects=0 is outside \[1, 6\]"),
    ({"objects": "2"}, "objects='2' is a string, not a number"),
    ({"objects": True}, "objects=true is a boolean, not a number"),
    ({"render_mode": "human"}, "render_mode='human' is unknown; choose one of rgb_array"),
    ({"time_limit_s": float("nan")}, "time_limit_s=nan is not a finite number"),
    ({"locations": 2}, r"locations=2 is outside \[3, 30\]"),
])
def test_bad_arguments_name_the_value_and_the_choices(kwargs, message):
    with pytest.raises(ValueError, match=message):
        imitate.envs.PusherEnv(**kwargs)
    if "render_mode" not in kwargs:  # gym.make serves 'human' through its HumanRendering
        with pytest.raises(ValueError, match=message):
            make(**kwargs)


def env_bad_values() -> list[tuple[type, str, object]]:
    """(env, argument, value) for every argument of both envs that sets an `EnvConfig` field:
    the wrong type, just past each bound of its rule, an unknown word for a choice."""
    out = []
    for env in (imitate.envs.PusherEnv, imitate.envs.HandEnv):
        arguments = inspect.signature(env).parameters
        for name, rule in config_rules(env.MAX_OBJECTS, env.ACTION_TYPES).items():
            if name not in arguments:
                continue
            values = [1 if isinstance(arguments[name].default, str) or rule.choices else "x"]
            if rule.lo is not None:
                values += [rule.lo if rule.open_lo else rule.lo - 1, rule.hi + 1]
            values += ["nope"] if rule.choices else []
            out += [(env, name, value) for value in values]
    return out


@pytest.mark.parametrize(("env", "name", "value"), env_bad_values(), ids=str)
def test_every_env_argument_is_checked_by_its_rule(env, name, value):
    with pytest.raises(ValueError, match=f"^{name}="):
        env(**{name: value})


def test_bad_ids_and_hand_arguments():
    with pytest.raises(gym.error.Error, match="Environment `Nope` doesn't exist in namespace "
                                              "imitate"):
        gym.make("imitate/Nope-v0")
    with pytest.raises(ValueError, match=r"action_type='primitives' is unknown; choose one of "
                                         "velocity_grasp"):
        make("imitate/Hand-v0", action_type="primitives")
    with pytest.raises(ValueError, match=r"objects=11 is outside \[1, 10\]"):
        make("imitate/Hand-v0", objects=11)


@pytest.mark.parametrize(("action", "message"), [
    (np.array([1.5], np.float32), r"pusher.speed_mps=1.5 is outside \[-1.2, 1.2\]"),
    (np.array([np.nan], np.float32), r"pusher.speed_mps=nan is not a finite number; give a "
                                     r"value in \[-1.2, 1.2\]"),
    (np.array([-np.inf]), "is not a finite number"),
    (np.array([0.1, 0.2], np.float32), r"shape \(2,\); this environment takes shape \(1,\)"),
    (np.array([[0.1]], np.float32), r"shape \(1, 1\)"),
    (0.5, r"shape \(\); this environment takes shape \(1,\)"),
    (np.array(["fast"]), "dtype <U4; give real numbers"),
    (np.array([1j]), "dtype complex128"),
    (np.array([True]), "dtype bool"),
    ([None], "dtype object"),
    ("fast", "dtype <U4"),
])
def test_bad_continuous_actions_are_refused_before_the_physics(action, message):
    env = make(obs_type="state")
    env.reset(seed=0)
    before = env.unwrapped.physics.frame
    with pytest.raises(ValueError, match=message):
        env.step(action)
    assert env.unwrapped.physics.frame == before
    env.step(np.array([0.3], np.float32))
    assert env.unwrapped.physics.frame == before + 1


@pytest.mark.parametrize(("action", "message"), [
    (14, r"action=14 is outside 0..13 \(move_0 .. push_right_2\)"),
    (-1, "action=-1 is outside 0..13"),
    (np.int64(99), "action=99 is outside"),
    (1.0, "action=1.0 is not an integer; give one of 0..13"),
    (True, "action=True is not an integer"),
    (np.array([3]), "is not an integer"),
    ("3", "action='3' is not an integer"),
])
def test_bad_primitive_actions_name_the_valid_range(action, message):
    env = make(obs_type="state", action_type="primitives")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    env.step(np.array(3))  # a 0-d integer array is an action


@pytest.mark.parametrize(("action", "message"), [
    (np.array([0.0, 0.0, 1.5], np.float32), r"hand.grasp=1.5 is outside \[0, 1\]"),
    (np.array([3.0, 0.0, 0.0], np.float32), r"hand.vx_mps=3 is outside \[-2.5, 2.5\]"),
    (np.array([0.0, np.nan, 0.0], np.float32), "hand.vy_mps=nan is not a finite number"),
    (np.zeros(2, np.float32), r"shape \(2,\); this environment takes shape \(3,\) "
                              r"\(hand.vx_mps, hand.vy_mps, hand.grasp\)"),
])
def test_bad_hand_actions_name_the_entry_and_its_range(action, message):
    env = make("imitate/Hand-v0", obs_type="state")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_step_before_reset_is_refused():
    for env in (make(), make("imitate/Hand-v0").unwrapped, make().unwrapped):
        with pytest.raises(gym.error.ResetNeeded):
            env.step(env.action_space.sample())
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        _ = make().unwrapped.state_names


def test_bench_reports_the_environment_and_its_peer():
    figures = run_benchmarks(["env_steps_per_second", "env_steps_per_second_gym_pusht"],
                             quick=True)
    assert figures["env_steps_per_second"] > 0
    peer = figures["env_steps_per_second_gym_pusht"]
    assert peer is None or peer > 0


def load_baseline():
    path = Path(__file__).parent.parent / "benchmarks" / "pusher_ppo.py"
    spec = importlib.util.spec_from_file_location("pusher_ppo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_ppo_baseline_trains_the_same_way_from_the_same_seed():
    ppo = load_baseline()
    steps = 8 * 64 * ppo.REPEAT  # one update

    def trained(seed):
        agent, stats = ppo.train(1, steps, np.random.default_rng(seed),
                                 torch.Generator().manual_seed(seed))
        return [p.detach().clone() for p in agent.parameters()], stats

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the script runs
    try:
        first, stats = trained(0)
        again, _ = trained(0)
        other, _ = trained(1)
    finally:
        torch.set_num_threads(threads)
    assert stats["env_steps"] == steps
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(first, other, strict=True))


def test_the_baselines_features_see_items_relative_to_the_cart():
    ppo = load_baseline()
    env = make(obs_type="state", objects=2)
    state, _ = env.reset(seed=0)
    x = ppo.features(torch.tensor(state)[None], 2)[0]
    cart_x, items = state[0], state[4:].reshape(2, 6)
    assert x[2].item() == pytest.approx((items[0, 0] - cart_x) / 4.0, rel=1e-6)
    assert x[3].item() == np.sign(items[0, 0] - cart_x) and x[4].item() == 0.0
    binned = state.copy()
    binned[4 + 6 + 1] = 0.5  # item 1 below the floor: in a bin
    y = ppo.features(torch.tensor(binned)[None], 2)[0]
    assert y[7].item() == 0.0 and y[9].item() == 1.0
