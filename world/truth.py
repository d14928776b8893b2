"""Ground truth per frame, read from the physics and the rendered mask.

Only the world and the scoring code read this; perception never does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from world.physics import CollisionEvent, Physics
from world.vocabulary import REST_SPEED_MPS, SETTLE_FRAMES, SETTLE_VY_MPS, KinematicFacts, label_of

MIN_VISIBLE_FRAC = 1.0 / 3.0


@dataclass(frozen=True)
class Truth:
    """Exact state of every object (N) and the agent over T frames, SI units, y up.

    `contacts[t, i]` has N + 2 columns: static geometry, the pusher, then each object.
    `bin_index` is -1 outside every bin. `label` holds `world.vocabulary.Behaviour` codes.
    """

    names: tuple[str, ...]
    shapes: tuple[str, ...]
    colours: tuple[str, ...]
    xy_m: np.ndarray  # (T, N, 2)
    angle_rad: np.ndarray  # (T, N)
    v_mps: np.ndarray  # (T, N, 2)
    omega_radps: np.ndarray  # (T, N)
    visible_frac: np.ndarray  # (T, N)
    contacts: np.ndarray  # (T, N, N + 2) bool
    grasped: np.ndarray  # (T, N) bool
    bin_index: np.ndarray  # (T, N) int8
    label: np.ndarray  # (T, N) int8
    agent: str
    agent_xy_m: np.ndarray  # (T, 2)
    agent_v_mps: np.ndarray  # (T, 2)
    events: tuple[CollisionEvent, ...]

    @property
    def n_frames(self) -> int:
        return self.xy_m.shape[0]

    def visible(self) -> np.ndarray:
        """(T, N) bool: at least a third of the object is visible in the image."""
        return self.visible_frac >= MIN_VISIBLE_FRAC


def grasped_mask(physics: Physics) -> np.ndarray:
    """(N,) bool: the object the hand holds."""
    grasped = np.zeros(len(physics.bodies), dtype=bool)
    if physics.grasped is not None:
        grasped[physics.grasped] = True
    return grasped


class Labeller:
    """Every object's behaviour label, frame by frame: the vocabulary's rules
    (`world.vocabulary`) on the physics' contacts and velocities, with the state the rules carry
    from frame to frame (an impact not yet settled). Call `label` once after every frame."""

    def __init__(self, physics: Physics):
        n = len(physics.bodies)
        self.physics = physics
        self.bouncing = np.zeros(n, dtype=bool)
        self.settled_frames = np.zeros(n, dtype=np.int64)

    def label(self, bins: np.ndarray) -> np.ndarray:
        """(N,) int8 `Behaviour` codes of the current frame; `bins` is `physics.bin_index` of
        the objects' centres."""
        ph = self.physics
        v, omega = ph.v_mps, ph.omega_radps
        touched = ph.touched_this_frame | (ph.touching > 0).any(axis=1)
        grasped = grasped_mask(ph)
        self.bouncing |= ph.impact_this_frame
        calm = touched & (np.abs(v[:, 1]) < SETTLE_VY_MPS) & ~ph.impact_this_frame
        self.settled_frames = np.where(calm, self.settled_frames + 1, 0)
        self.bouncing &= ~(grasped | (self.settled_frames >= SETTLE_FRAMES))
        speed = np.hypot(v[:, 0], v[:, 1])
        slip = np.abs(v[:, 0] + omega * ph.radius_m)
        return np.array(
            [
                label_of(
                    KinematicFacts(
                        speed_mps=float(speed[i]),
                        omega_radps=float(omega[i]),
                        slip_mps=float(slip[i]),
                        is_ball=bool(ph.is_ball[i]),
                        carried=bool(grasped[i]),
                        pushed=bool(ph.pusher_touch_this_frame[i]),
                        falling=bool(
                            not touched[i] and not self.bouncing[i] and not grasped[i]
                            and speed[i] > REST_SPEED_MPS
                        ),
                        bouncing=bool(self.bouncing[i]),
                        in_bin=bool(bins[i] >= 0),
                    )
                )
                for i in range(len(speed))
            ],
            dtype=np.int8,
        )


class TruthRecorder:
    """Accumulates one `Truth` frame by frame; its `labeller` keeps the state the label rules
    need."""

    def __init__(self, physics: Physics):
        spec = physics.spec
        self.physics = physics
        ppm = spec.camera.width_px / spec.arena.width_m
        self.full_area_px = np.array(
            [math.pi * o.radius_m**2 if o.shape == "ball" else o.size_m**2 for o in spec.objects]
        ) * ppm**2
        self.labeller = Labeller(physics)
        self.rows: dict[str, list[np.ndarray]] = {
            k: []
            for k in (
                "xy_m", "angle_rad", "v_mps", "omega_radps", "visible_frac", "contacts",
                "grasped", "bin_index", "label", "agent_xy_m", "agent_v_mps",
            )
        }

    def record(self, mask: np.ndarray | None) -> None:
        """Append the current frame. `mask` is the renderer's instance mask for this frame, None
        where nothing is drawn (nothing is then visible)."""
        ph = self.physics
        n = len(ph.bodies)
        xy, v, omega = ph.xy_m.copy(), ph.v_mps.copy(), ph.omega_radps.copy()
        if mask is None:
            visible = np.zeros(n)
        else:
            counts = cv2.calcHist([mask], [0], None, [256], [0, 256]).ravel()[1 : n + 1]
            visible = np.minimum(1.0, counts / self.full_area_px)
        contacts = ph.touching > 0
        grasped = grasped_mask(ph)
        bins = ph.bin_index(xy)
        labels = self.labeller.label(bins)
        r = self.rows
        r["xy_m"].append(xy)
        r["angle_rad"].append(ph.angle_rad.copy())
        r["v_mps"].append(v)
        r["omega_radps"].append(omega)
        r["visible_frac"].append(visible.astype(np.float32))
        r["contacts"].append(contacts)
        r["grasped"].append(grasped)
        r["bin_index"].append(bins.astype(np.int8))
        r["label"].append(labels)
        r["agent_xy_m"].append(ph.agent_xy_m())
        r["agent_v_mps"].append(ph.agent_velocity_mps())

    def finish(self) -> Truth:
        spec = self.physics.spec
        arrays = {k: np.stack(v) for k, v in self.rows.items()}
        return Truth(
            names=tuple(o.name for o in spec.objects),
            shapes=tuple(o.shape for o in spec.objects),
            colours=tuple(o.colour for o in spec.objects),
            agent=self.physics.agent or "none",
            events=tuple(self.physics.events),
            **arrays,
        )
