"""Per-frame agent data in recordings (`world/state/<name>`, `world/action/<name>`,
`world/reward`, `world/success`): the columns are `world.state`'s vectors, and the recorded hand
commands, replayed in a fresh physics from the recorded scene, reproduce the recorded
trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from observe.io import read_agent_data, read_recording
from world.demonstrator import run_demonstration
from world.episode import Episode
from world.generate import generate_scene
from world.physics import Physics
from world.record import FLUSH_FRAMES, save_episode
from world.state import action_names, state_names
from world.tasks import task_named

REPLAY_TOL_M = 1e-6


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Episode, Path]:
    """A real demonstration (the hand grasps, carries and releases two items), saved."""
    episode = run_demonstration(generate_scene("clean", 0, 2), 0)
    assert episode.success
    return episode, save_episode(episode, tmp_path_factory.mktemp("agent") / "demo.rrd")


def test_recorded_columns_are_the_state_and_action_vectors(demo):
    episode, path = demo
    data = read_agent_data(path)
    assert data.state_names == state_names(episode.spec, "hand")
    assert data.action_names == action_names("hand") == ("hand.vx_mps", "hand.vy_mps",
                                                         "hand.grasp")
    assert data.states.shape == (episode.n_frames, len(data.state_names))
    np.testing.assert_array_equal(data.states, episode.states)
    np.testing.assert_array_equal(data.actions, episode.actions)
    truth = episode.truth
    # The state is the truth: the agent's pose and velocity, then each object's.
    np.testing.assert_array_equal(data.states[:, 0:2], truth.agent_xy_m)
    np.testing.assert_array_equal(data.states[:, 2:4], truth.agent_v_mps)
    np.testing.assert_array_equal(data.states[:, 4:6], truth.xy_m[:, 0])
    np.testing.assert_array_equal(data.states[:, 6], truth.angle_rad[:, 0])
    # grasp is 1 exactly while the hand holds the item in the next frame's truth.
    np.testing.assert_array_equal(data.actions[:-1, 2] > 0.5, truth.grasped[1:].any(axis=1))
    task = task_named(episode.spec.task)
    rewards = [task.reward(episode.spec, truth.xy_m[t, :, 0], truth.bin_index[t])
               for t in range(episode.n_frames)]
    np.testing.assert_array_equal(data.rewards, rewards)
    assert data.successes[-1] and not data.successes[0]
    assert data.rewards[0] < 0 == data.rewards[-1]


def test_replaying_the_recorded_commands_reproduces_the_trajectory(demo):
    _, path = demo
    data = read_agent_data(path)
    spec = read_recording(path).spec
    physics = Physics(spec, "hand")
    vx, vy, grasp = data.actions.T
    assert grasp.max() == 1.0 and grasp[-1] == 0.0  # the item was taken and let go
    held = False
    replayed = [np.concatenate([physics.agent_xy_m(), physics.xy_m.ravel()])]
    for t in range(len(vx) - 1):
        if grasp[t] and not held:
            hand = physics.agent_xy_m()
            physics.grasp(int(np.argmin(np.hypot(*(physics.xy_m - hand).T))))
        elif held and not grasp[t]:
            physics.release()
        held = bool(grasp[t])
        physics.set_hand_velocity(vx[t], vy[t])
        physics.step_frame()
        replayed.append(np.concatenate([physics.agent_xy_m(), physics.xy_m.ravel()]))
    objects_xy = data.states[:, 4:].reshape(len(vx), -1, 6)[:, :, :2]
    recorded = np.concatenate([data.states[:, 0:2], objects_xy.reshape(len(vx), -1)], axis=1)
    assert np.abs(np.array(replayed) - recorded).max() < REPLAY_TOL_M
    # The item travelled (carried by the hand), so the comparison is not of a still world.
    assert np.abs(recorded[-1, 2:] - recorded[0, 2:]).max() > 0.1


def test_a_recording_flushed_mid_episode_holds_every_frame_once(demo):
    episode, path = demo
    assert episode.n_frames > FLUSH_FRAMES  # the stream was flushed mid-episode
    recorded = read_recording(path)
    np.testing.assert_array_equal(recorded.frames, episode.frames)
    data = read_agent_data(path)
    assert np.isfinite(data.states).all() and np.isfinite(data.actions).all()
