"""Run a scene with an agent script frame by frame: physics, rendering, ground truth."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from world.camera import CameraModel
from world.physics import CollisionEvent, Physics
from world.render import Renderer, apply_effects
from world.spec import SceneSpec
from world.state import action_names, action_vector, state_names, state_vector
from world.tasks import task_named
from world.truth import Truth, TruthRecorder
from world.visuals import Drift
from world.vocabulary import Behaviour

Script = Callable[[Physics, np.random.Generator], Iterator[None]]
SETTLE_LIMIT_S = 4.0


@dataclass(frozen=True)
class Episode:
    """One run: frames as the camera saw them, the camera model, and exact ground truth.

    Frame t shows the state after t frame periods; frame 0 is the initial scene. An episode
    run without rendering has no frames or masks (zero-length arrays), only its truth.
    """

    spec: SceneSpec
    seed: int
    agent: str
    camera: CameraModel
    frames: np.ndarray  # (T, H, W, 3) uint8 RGB, camera effects applied
    masks: np.ndarray  # (T, H, W) uint8 instance ids (see world.render)
    truth: Truth
    success: bool
    timed_out: bool = False  # the script was cut off by run_episode's max_duration_s
    # Per-frame agent data (`world.state`), as each `Frame` carried it; None where not kept.
    states: np.ndarray | None = None  # (T, S) float64 observation.state
    actions: np.ndarray | None = None  # (T, A) float64
    rewards: np.ndarray | None = None  # (T,) float64 task reward
    frames_png: tuple[bytes, ...] = field(default=(), repr=False)  # `png_frame` of each frame

    @property
    def n_frames(self) -> int:
        return self.truth.n_frames

    @property
    def frame_period_s(self) -> float:
        return self.spec.physics.frame_period_s

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) * self.frame_period_s

    def failure(self) -> str | None:
        """Why the task was not reached, in one line (None on success)."""
        if self.success:
            return None
        done = task_named(self.spec.task).done(self.spec, self.truth.xy_m[-1, :, 0],
                                               self.truth.bin_index[-1])
        missed = [o.name for o, ok in zip(self.spec.objects, done, strict=True) if not ok]
        why = (f"{len(missed)} of {len(self.spec.objects)} items are not at their goal "
               f"({', '.join(missed)})")
        if self.timed_out:
            why += f"; the {self.agent} ran out of time at {self.duration_s:.1f} s"
        return why


@dataclass(frozen=True)
class Frame:
    """One frame of an episode as it is produced, for writers that stream (a recording, a
    dataset, a video) so that memory does not grow with the episode's length.

    `action` is the command applied while the world moves from this frame to the next
    (`world.state`'s convention; on the last frame, the command still in force). `reward` and
    `success` are the task's for this frame's state; `done` marks the episode's last frame.
    """

    index: int
    time_s: float
    image: np.ndarray | None  # (H, W, 3) uint8 RGB, camera effects applied; None unrendered
    mask: np.ndarray | None  # (H, W) uint8 instance ids; None unrendered
    state: np.ndarray  # (S,) float64 observation.state, in world.state.state_names order
    action: np.ndarray  # (A,) float64, in world.state.action_names order
    label: np.ndarray  # (N,) int8 ground-truth world.vocabulary.Behaviour per object
    bin_index: np.ndarray  # (N,) int8, -1 outside every bin
    reward: float
    success: bool
    done: bool
    visible_frac: np.ndarray | None = None  # (N,) float32 visible share of each object
    events: tuple[CollisionEvent, ...] = ()  # collisions that began on the way to this frame


class EpisodeStream:
    """Runs `script` (a generator that sets the agent's commands before each frame) to its end,
    then lets the world settle (at most `SETTLE_LIMIT_S`), yielding each `Frame` as soon as its
    action is known. One seed drives everything: the script, the camera noise and the visuals'
    scenery and drift each get a child rng. Without `render` no frame is drawn: the physics and
    the truth (its labels read the physics alone) are the same. `on_render` sees each frame's
    rendering before camera effects and its mask (training data for a learned segmenter).

    Iterate it once; afterwards `truth`, `success` and `timed_out` hold the outcome."""

    def __init__(
        self,
        spec: SceneSpec,
        agent: str | None,
        script: Script,
        seed: int,
        max_duration_s: float = 60.0,
        render: bool = True,
        on_render: Callable[[np.ndarray, np.ndarray], None] | None = None,
    ):
        self.spec = spec.validate()
        self.agent = agent
        self.seed = seed
        rng = np.random.default_rng(seed)
        self._script_rng, self._camera_rng, visuals_rng = rng.spawn(3)
        self._physics = Physics(self.spec, agent)
        self._renderer = Renderer(self.spec, visuals_rng)
        self._drift = Drift.draw(self.spec.visuals, visuals_rng)
        self._script = script
        self.render = render  # whether frames are drawn
        self._on_render = on_render
        self.max_frames = int(round(max_duration_s * self.spec.physics.frame_rate_hz))
        self.camera: CameraModel = self._renderer.camera
        self.state_names = state_names(self.spec, agent)
        self.action_names = action_names(agent)
        self.truth: Truth | None = None
        self.success: bool | None = None
        self.timed_out: bool | None = None

    def __iter__(self) -> Iterator[Frame]:
        if self.truth is not None:
            raise RuntimeError("an EpisodeStream runs once; make a new one to run it again")
        spec, physics = self.spec, self._physics
        task = task_named(spec.task)
        recorder = TruthRecorder(physics)
        labels = recorder.rows["label"]
        period_s = spec.physics.frame_period_s
        events_seen = 0

        def capture() -> dict:
            nonlocal events_seen
            t = len(labels)
            image = mask = None
            if self.render:
                img, mask = self._renderer.render(physics)
                if self._on_render is not None:
                    self._on_render(img, mask)
                gain, contrast = self._drift.at(t * period_s)
                image = apply_effects(img, spec.camera, self._camera_rng, gain, contrast)
            recorder.record(mask)
            x_m, bins = physics.xy_m[:, 0].copy(), recorder.rows["bin_index"][-1]
            events = tuple(physics.events[events_seen:])
            events_seen = len(physics.events)
            return dict(index=t, time_s=t * period_s, image=image, mask=mask,
                        state=state_vector(physics), label=labels[-1], bin_index=bins,
                        visible_frac=recorder.rows["visible_frac"][-1], events=events,
                        reward=task.reward(spec, x_m, bins),
                        success=bool(task.success(spec, x_m, bins)))

        pending = capture()
        steps = self._script(physics, self._script_rng)
        settle_frames = int(round(SETTLE_LIMIT_S * spec.physics.frame_rate_hz))
        script_done, quiet_since = False, None
        while len(labels) <= self.max_frames:
            if not script_done:
                script_done = next(steps, StopIteration) is StopIteration
                if script_done:
                    quiet_since = len(labels)
            yield Frame(**pending, action=action_vector(physics), done=False)
            physics.step_frame()
            pending = capture()
            if script_done:
                settled = np.isin(labels[-1], (Behaviour.resting, Behaviour.in_bin)).all()
                if settled or len(labels) - quiet_since >= settle_frames:
                    break
        self.truth = recorder.finish()
        self.success = bool(task.success(spec, self.truth.xy_m[-1, :, 0],
                                         self.truth.bin_index[-1]))
        self.timed_out = not script_done
        yield Frame(**pending, action=action_vector(physics), done=True)

    def outcome(self, frames: np.ndarray | None = None, masks: np.ndarray | None = None,
                states: np.ndarray | None = None, actions: np.ndarray | None = None,
                rewards: np.ndarray | None = None) -> Episode:
        """The finished run as an `Episode`; without `frames` it holds none (zero-length
        arrays), only the truth, so a streaming caller can report on it without the images."""
        if self.truth is None:
            raise RuntimeError("the EpisodeStream has not run yet; iterate it first")
        h, w = self.spec.camera.height_px, self.spec.camera.width_px
        return Episode(
            spec=self.spec,
            seed=self.seed,
            agent=self.agent or "none",
            camera=self.camera,
            frames=np.empty((0, h, w, 3), np.uint8) if frames is None else frames,
            masks=np.empty((0, h, w), np.uint8) if masks is None else masks,
            truth=self.truth,
            success=self.success,
            timed_out=self.timed_out,
            states=states,
            actions=actions,
            rewards=rewards,
        )


def png_frame(image: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 RGB frame as a PNG file."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"PNG encoding of a {image.shape} frame failed")
    return png.tobytes()


def run_episode(
    spec: SceneSpec,
    agent: str | None,
    script: Script,
    seed: int,
    max_duration_s: float = 60.0,
    progress: Callable[[int], None] | None = None,
    render: bool = True,
    on_render: Callable[[np.ndarray, np.ndarray], None] | None = None,
    as_png: bool = False,
) -> Episode:
    """An `EpisodeStream` run to its end and held in memory as one `Episode` (`collect`)."""
    return collect(EpisodeStream(spec, agent, script, seed, max_duration_s, render, on_render),
                   progress, as_png)


def collect(stream: EpisodeStream, progress: Callable[[int], None] | None = None,
            as_png: bool = False) -> Episode:
    """The stream run to its end and held as one `Episode` (for callers that want every frame
    at once: tests, the Python API, perception); `as_png` keeps each frame as a PNG file
    instead (`Episode.frames_png`, for a log: memory of a few KB a frame) and no masks."""
    h, w = stream.spec.camera.height_px, stream.spec.camera.width_px
    render = stream.render
    # Room for the longest episode, written in place: pages never written are never resident,
    # and the episode is not held twice as it would be by stacking a list of frames.
    size = stream.max_frames + 1 if render and not as_png else 0
    frames = np.empty((size, h, w, 3), dtype=np.uint8)
    masks = np.empty((size, h, w), dtype=np.uint8)
    pngs, states, actions, rewards = [], [], [], []
    n = 0
    for frame in stream:
        if render and as_png:
            pngs.append(png_frame(frame.image))
        elif render:
            frames[frame.index], masks[frame.index] = frame.image, frame.mask
        states.append(frame.state)
        actions.append(frame.action)
        rewards.append(frame.reward)
        n = frame.index + 1
        if progress is not None:
            progress(n)
    episode = stream.outcome(frames[:n], masks[:n], np.stack(states), np.stack(actions),
                             np.array(rewards))
    return replace(episode, frames_png=tuple(pngs)) if pngs else episode
