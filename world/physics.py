"""The physics layer: a pymunk space built from a `SceneSpec`, stepped one frame at a time.

Like dm_control's Physics, this knows bodies, joints and contacts, not tasks. Controllers and
demonstrator scripts (the task layer) set the agent's commands between frames.

Static geometry is the floor, cut by one pit per bin (each pit has a container under it), and a
wall at each end. Collision types identify shapes in callbacks: pymunk 7 hands callbacks fresh
shape views, so identity would not work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
import pymunk.batch as batch

from world.errors import SceneError
from world.spec import SceneSpec
from world.vocabulary import IMPACT_SPEED_MPS

CT_STATIC = 1
CT_PUSHER = 2
CT_OBJECT0 = 100

FLOOR_FRICTION = 1.0
FLOOR_ELASTICITY = 0.8
PUSHER_FRICTION = 0.2
NO_PRIMITIVE = -1
NO_COLLISION = pymunk.ShapeFilter(categories=0b1000, mask=0)
_FIELDS = (
    batch.BodyFields.BODY_ID
    | batch.BodyFields.ANGLE
    | batch.BodyFields.POSITION
    | batch.BodyFields.VELOCITY
    | batch.BodyFields.ANGULAR_VELOCITY
)
_STRIDE = batch.get_body_layout(_FIELDS).float_stride  # rows are [angle, x, y, vx, vy, omega]


@dataclass(frozen=True)
class CollisionEvent:
    """Two shapes began touching. `a` is always an object; `b` an object, 'static' or 'pusher'."""

    frame: int
    a: str
    b: str
    normal_speed_mps: float


def static_boxes(spec: SceneSpec) -> list[tuple[float, float, float, float]]:
    """Axis-aligned static boxes (x0, y0, x1, y1) in metres: walls, floor pieces, pit bottoms."""
    a = spec.arena
    boxes = [(0.0, 0.0, a.inner_left_m, a.height_m), (a.inner_right_m, 0.0, a.width_m, a.height_m)]
    x = a.inner_left_m
    for b in sorted(spec.bins, key=lambda b: b.x_m):
        boxes.append((x, 0.0, b.left_m, a.floor_y_m))
        boxes.append((b.left_m, 0.0, b.right_m, a.floor_y_m - b.depth_m))
        x = b.right_m
    boxes.append((x, 0.0, a.inner_right_m, a.floor_y_m))
    return boxes


class Physics:
    """A pymunk world for one scene. `agent` is 'hand', 'pusher' or None (objects only).
    Without `truth` the world keeps only the contact counts its dynamics need, not the
    per-frame contact flags and collision events ground truth reads: the same motion, for
    runs where only the outcome counts (the internal model's trials)."""

    def __init__(self, spec: SceneSpec, agent: str | None = "hand", truth: bool = True):
        if agent not in ("hand", "pusher", None):
            raise ValueError(f"agent={agent!r} is unknown; use 'hand', 'pusher' or None")
        self.spec = spec.validate()
        self.agent = agent
        self.truth = truth  # keep what ground truth reads: per-frame contact flags and events
        self.frame = 0
        cfg = spec.physics
        self.dt_s = cfg.substep_s
        self.substeps = cfg.substeps_per_frame
        space = pymunk.Space()
        space.gravity = (0.0, -cfg.gravity_mps2)
        space.iterations = cfg.solver_iterations
        space.collision_slop = 0.0005
        self.space = space
        for x0, y0, x1, y1 in static_boxes(spec):
            poly = pymunk.Poly(space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            poly.friction = FLOOR_FRICTION
            poly.elasticity = FLOOR_ELASTICITY
            poly.collision_type = CT_STATIC
            space.add(poly)

        self.names = tuple(o.name for o in spec.objects)
        self.is_ball = np.array([o.shape == "ball" for o in spec.objects])
        self.radius_m = np.array([o.radius_m for o in spec.objects])
        self._balls = [i for i, o in enumerate(spec.objects) if o.shape == "ball"]
        self._bins = [(k, b.left_m, b.right_m, spec.arena.floor_y_m - b.depth_m)
                      for k, b in enumerate(spec.bins)]
        self.bodies: list[pymunk.Body] = []
        for i, o in enumerate(spec.objects):
            if o.shape == "ball":
                body = pymunk.Body(o.mass_kg, pymunk.moment_for_circle(o.mass_kg, 0, o.radius_m))
                shape: pymunk.Shape = pymunk.Circle(body, o.radius_m)
            else:
                body = pymunk.Body(o.mass_kg, pymunk.moment_for_box(o.mass_kg, (o.size_m,) * 2))
                shape = pymunk.Poly.create_box(body, (o.size_m, o.size_m))
            body.position = (o.x_m, o.y_m)
            body.angle = o.angle_rad
            shape.friction = o.friction
            shape.elasticity = o.elasticity
            shape.collision_type = CT_OBJECT0 + i
            space.add(body, shape)
            self.bodies.append(body)

        self.hand_body: pymunk.Body | None = None
        self.pusher_body: pymunk.Body | None = None
        if agent == "hand":
            h = spec.hand
            self.hand_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            self.hand_body.position = (h.x_m, h.y_m)
            hand_shape = pymunk.Circle(self.hand_body, h.radius_m)
            hand_shape.filter = NO_COLLISION
            space.add(self.hand_body, hand_shape)
        elif agent == "pusher":
            p = spec.pusher
            for o in spec.objects:
                above_floor = o.y_m > spec.arena.floor_y_m
                if abs(o.x_m - p.x_m) < p.width_m / 2 + o.bound_radius_m and above_floor and (
                    o.y_m - o.bound_radius_m < spec.arena.floor_y_m + p.height_m
                ):
                    raise SceneError(
                        f"the pusher at x_m={p.x_m:.3f} overlaps object {o.name!r} at "
                        f"x_m={o.x_m:.3f}; park the cart at least "
                        f"{p.width_m / 2 + o.bound_radius_m:.3f} m from it"
                    )
            self.pusher_body = pymunk.Body(p.mass_kg, math.inf)
            self.pusher_body.position = (p.x_m, spec.arena.floor_y_m + p.height_m / 2 + 0.001)
            cart = pymunk.Poly.create_box(self.pusher_body, (p.width_m, p.height_m))
            cart.friction = PUSHER_FRICTION
            cart.elasticity = 0.0
            cart.collision_type = CT_PUSHER
            space.add(self.pusher_body, cart)
        self.pusher_speed_cmd_mps = 0.0
        self.primitive_index = NO_PRIMITIVE  # the internal model's primitive being run, if any

        self.grasped: int | None = None
        self._grasp_joints: tuple[pymunk.Constraint, ...] = ()
        n = len(self.bodies)
        self.touching = np.zeros((n, 3 + n), dtype=np.int32)  # counts: static, pusher, objects...
        self.impact_this_frame = np.zeros(n, dtype=bool)
        self.pusher_touch_this_frame = np.zeros(n, dtype=bool)
        self.touched_this_frame = np.zeros(n, dtype=bool)
        self.events: list[CollisionEvent] = []
        space.on_collision(None, None, begin=self._begin, separate=self._separate)
        self._buffer = batch.Buffer()
        batch.get_space_bodies(self.space, _FIELDS, self._buffer)
        where = {int(b): k for k, b in enumerate(np.frombuffer(self._buffer.int_buf(), np.uintp))}
        self._order = np.array([where[b.id] for b in self.bodies], dtype=np.intp)
        self._read_state()

    def _read_state(self) -> None:
        """Copy every object's [angle, x, y, vx, vy, omega] out of pymunk in one batch call."""
        self._buffer.clear()
        batch.get_space_bodies(self.space, _FIELDS, self._buffer)
        rows = np.frombuffer(self._buffer.float_buf(), dtype=np.float64).reshape(-1, _STRIDE)
        self._rows = rows[self._order]  # fancy indexing copies out of the reused buffer

    # -- contacts ---------------------------------------------------------------------------
    def _column(self, ct: int) -> int:
        return 0 if ct == CT_STATIC else 1 if ct == CT_PUSHER else 3 + ct - CT_OBJECT0

    def _label(self, ct: int) -> str:
        return "static" if ct == CT_STATIC else "pusher" if ct == CT_PUSHER else self.names[
            ct - CT_OBJECT0
        ]

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        sa, sb = arbiter.shapes
        ca, cb = sa.collision_type, sb.collision_type
        if not self.truth:
            for me, other in ((ca, cb), (cb, ca)):
                if me >= CT_OBJECT0:
                    self.touching[me - CT_OBJECT0, self._column(other)] += 1
            return
        points = arbiter.contact_point_set.points
        p = points[0].point_a if points else sa.body.position
        n = arbiter.normal
        dv = sb.body.velocity_at_world_point(p) - sa.body.velocity_at_world_point(p)
        speed = abs(dv.dot(n))
        for me, other, body in ((ca, cb, sa.body), (cb, ca, sb.body)):
            if me < CT_OBJECT0:
                continue
            i = me - CT_OBJECT0
            self.touching[i, self._column(other)] += 1
            self.touched_this_frame[i] = True
            if other == CT_PUSHER:
                self.pusher_touch_this_frame[i] = True
            elif abs(body.velocity.dot(n)) > IMPACT_SPEED_MPS:
                self.impact_this_frame[i] = True
        first, second = (ca, cb) if ca >= CT_OBJECT0 else (cb, ca)
        if first >= CT_OBJECT0:
            self.events.append(
                CollisionEvent(self.frame + 1, self._label(first), self._label(second), speed)
            )

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        sa, sb = arbiter.shapes
        ca, cb = sa.collision_type, sb.collision_type
        for me, other in ((ca, cb), (cb, ca)):
            if me >= CT_OBJECT0:
                i = me - CT_OBJECT0
                self.touching[i, self._column(other)] = max(
                    0, self.touching[i, self._column(other)] - 1
                )

    # -- grasp ------------------------------------------------------------------------------
    def grasp(self, i: int) -> None:
        """Attach object i to the hand where they are now; the object keeps its angle."""
        if self.hand_body is None:
            raise ValueError("grasp needs a hand; this world's agent is " + repr(self.agent))
        if self.grasped is not None:
            raise ValueError(f"the hand already holds {self.names[self.grasped]!r}")
        body = self.bodies[i]
        pivot = pymunk.PivotJoint(self.hand_body, body, body.position)
        pivot.max_bias = 20.0
        gear = pymunk.GearJoint(self.hand_body, body, body.angle - self.hand_body.angle, 1.0)
        self._grasp_joints = (pivot, gear)
        self.space.add(*self._grasp_joints)
        self.grasped = i

    def release(self) -> None:
        if self.grasped is None:
            return
        self.space.remove(*self._grasp_joints)
        self._grasp_joints = ()
        self.grasped = None

    # -- stepping ---------------------------------------------------------------------------
    def set_hand_velocity(self, vx_mps: float, vy_mps: float) -> None:
        if self.hand_body is None:
            raise ValueError("this world has no hand")
        self.hand_body.velocity = (vx_mps, vy_mps)

    def step_frame(self) -> None:
        """Advance one frame: `substeps` fixed physics steps, then rolling resistance."""
        if self.truth:
            self.impact_this_frame[:] = False
            self.pusher_touch_this_frame[:] = self.touching[:, 1] > 0
            self.touched_this_frame[:] = self.touching.any(axis=1)
        # The substep loop calls Chipmunk through pymunk's own cffi handle (`pymunk.cp`), the
        # very calls that Space.step, Body.velocity and Body.apply_force_at_local_point make,
        # without their Python wrappers: the same numbers at about half the cost. The first
        # substep goes through Space.step for its checks of the bodies added.
        cp, space, dt = pymunk.cp, self.space._space, self.dt_s
        checked = self.frame > 0
        body = None if self.pusher_body is None else self.pusher_body._body
        p = self.spec.pusher
        cmd, mass, max_force = self.pusher_speed_cmd_mps, p.mass_kg, p.max_force_n
        for _ in range(self.substeps):
            if body is not None:
                err = cmd - cp.cpBodyGetVelocity(body).x
                force = mass * err / 0.05
                if force > max_force:
                    force = max_force
                elif force < -max_force:
                    force = -max_force
                cp.cpBodyApplyForceAtLocalPoint(body, (force, 0.0), (0.0, 0.0))
            if checked:
                cp.cpSpaceStep(space, dt)
            else:
                self.space.step(dt)
                checked = True
        self._read_state()
        self._rolling_resistance()
        self.frame += 1

    def _rolling_resistance(self) -> None:
        """Balls on a support lose speed at mu_rr * g per second (pymunk has no rolling drag)."""
        if not self._balls:
            return
        cfg = self.spec.physics
        dv = cfg.rolling_resistance * cfg.gravity_mps2 * cfg.frame_period_s
        rows, touching = self._rows, self.touching
        for i in self._balls:
            _, _, _, vx, vy, omega = rows[i].tolist()
            if i == self.grasped or not abs(vy) < 0.2:
                continue
            speed = float(np.hypot(vx, vy))
            if not speed > 1e-3 or not (touching[i, 0] or touching[i, 3:].any()):
                continue
            scale = max(0.0, speed - dv) / speed
            vx, vy, omega = vx * scale, vy * scale, omega * scale
            rows[i, 3:6] = (vx, vy, omega)
            body = self.bodies[i]
            body.velocity = (vx, vy)
            body.angular_velocity = omega

    # -- state ------------------------------------------------------------------------------
    def pose_rows(self) -> list[list[float]]:
        """[angle, x, y] per object as plain floats (fast to iterate, for the renderer)."""
        return self._rows[:, :3].tolist()

    def state_rows(self) -> np.ndarray:
        """(N, 6) rows [angle, x, y, vx, vy, omega] per object at the current frame (a view)."""
        return self._rows

    @property
    def xy_m(self) -> np.ndarray:
        """Object centres (N, 2) at the current frame."""
        return self._rows[:, 1:3]

    @property
    def angle_rad(self) -> np.ndarray:
        return self._rows[:, 0]

    @property
    def v_mps(self) -> np.ndarray:
        return self._rows[:, 3:5]

    @property
    def omega_radps(self) -> np.ndarray:
        return self._rows[:, 5]

    def agent_xy_m(self) -> np.ndarray:
        body = self.hand_body if self.agent == "hand" else self.pusher_body
        if body is None:
            return np.full(2, np.nan)
        return np.array(body.position, dtype=np.float64)

    def agent_velocity_mps(self) -> np.ndarray:
        body = self.hand_body if self.agent == "hand" else self.pusher_body
        if body is None:
            return np.zeros(2)
        return np.array(body.velocity, dtype=np.float64)

    def bin_index(self, xy_m: np.ndarray) -> np.ndarray:
        """Index of the bin whose container holds each point, or -1."""
        out = np.full(len(xy_m), -1, dtype=np.int64)
        floor_y = self.spec.arena.floor_y_m
        x, y = xy_m[:, 0], xy_m[:, 1]
        below = y < floor_y
        for k, left_m, right_m, bottom_m in self._bins:
            out[(x > left_m) & (x < right_m) & below & (y > bottom_m)] = k
        return out
