"""Agent primitives as generators: each `next()` sets the agent's commands for one frame.

Composing them with `yield from` reads top to bottom like the plan it carries out. The hand is
kinematic, so its velocity is set directly, within bounded speed and acceleration. The pusher is
a dynamic cart: its drive force tracks a commanded speed (see `Physics.step_frame`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

from world.physics import Physics

POSITION_TOL_M = 0.002
PUSHER_BRAKE_MPS2 = 3.0
PUSH_SPEED_MPS = 0.6
PUSH_TIMEOUT_S = 8.0


class ControlError(RuntimeError):
    """A primitive cannot be carried out from the current state (e.g. pushing from the wrong
    side); the internal model records such attempts as failures."""


def hand_to(
    physics: Physics, x_m: float, y_m: float, speed_mps: float | None = None
) -> Iterator[None]:
    """Move the hand to (x_m, y_m) and stop there: speed and acceleration stay within bounds."""
    h = physics.spec.hand
    vmax = min(speed_mps or h.max_speed_mps, h.max_speed_mps)
    a = h.max_accel_mps2
    dt = physics.spec.physics.frame_period_s
    body = physics.hand_body
    while True:
        px, py = body.position
        vx, vy = body.velocity
        dx, dy = x_m - px, y_m - py
        dist = math.hypot(dx, dy)
        if dist < POSITION_TOL_M and math.hypot(vx, vy) < a * dt:
            physics.set_hand_velocity(0.0, 0.0)
            yield
            return
        speed = min(vmax, math.sqrt(2.0 * a * dist), dist / dt)
        wx, wy = dx / max(dist, 1e-12) * speed, dy / max(dist, 1e-12) * speed
        ex, ey = wx - vx, wy - vy
        err = math.hypot(ex, ey)
        if err > a * dt:
            ex, ey = ex * a * dt / err, ey * a * dt / err
        physics.set_hand_velocity(vx + ex, vy + ey)
        yield


def hand_wait(physics: Physics, seconds: float) -> Iterator[None]:
    physics.set_hand_velocity(0.0, 0.0)
    for _ in range(int(round(seconds * physics.spec.physics.frame_rate_hz))):
        yield


def hand_throw(
    physics: Physics, release_xy_m: tuple[float, float], release_v_mps: tuple[float, float]
) -> Iterator[None]:
    """Swing along the release direction at maximum acceleration, let go at `release_xy_m`
    with velocity `release_v_mps`, then brake to a stop."""
    a = physics.spec.hand.max_accel_mps2
    dt = physics.spec.physics.frame_period_s
    vx, vy = release_v_mps
    speed = math.hypot(vx, vy)
    ux, uy = vx / speed, vy / speed
    frames = max(1, math.ceil(speed / (a * dt)))
    step = speed / frames
    run_up = sum(k * step * dt for k in range(1, frames + 1))
    yield from hand_to(physics, release_xy_m[0] - ux * run_up, release_xy_m[1] - uy * run_up)
    for k in range(1, frames + 1):
        physics.set_hand_velocity(ux * k * step, uy * k * step)
        yield
    physics.release()
    for k in range(frames - 1, -1, -1):
        physics.set_hand_velocity(ux * k * step, uy * k * step)
        yield


def pusher_to(physics: Physics, x_m: float, speed_mps: float | None = None) -> Iterator[None]:
    """Drive the cart's centre to `x_m` and stop, braking at `PUSHER_BRAKE_MPS2`."""
    p = physics.spec.pusher
    vmax = min(speed_mps or p.max_speed_mps, p.max_speed_mps)
    a = physics.spec.arena
    lo, hi = a.inner_left_m + p.width_m / 2, a.inner_right_m - p.width_m / 2
    if not lo <= x_m <= hi:
        raise ControlError(f"pusher target x_m={x_m:.3f} is outside [{lo:.3f}, {hi:.3f}] m")
    body = physics.pusher_body
    limit = int(PUSH_TIMEOUT_S * physics.spec.physics.frame_rate_hz)
    for _ in range(limit):
        dx = x_m - body.position.x
        if abs(dx) < 0.005 and abs(body.velocity.x) < 0.02:
            break
        physics.pusher_speed_cmd_mps = math.copysign(
            min(vmax, math.sqrt(2.0 * PUSHER_BRAKE_MPS2 * abs(dx))), dx
        )
        yield
    physics.pusher_speed_cmd_mps = 0.0


def pusher_push(
    physics: Physics, i: int, direction: int, distance_m: float
) -> Iterator[None]:
    """Push object i by `distance_m` to the left (direction -1) or right (+1).

    The cart drives to the object's far side (the side opposite `direction`), then drives on at
    `PUSH_SPEED_MPS` for `distance_m` or until the object drops into a pit, then brakes.
    Raises ControlError if the cart is on the wrong side of the object to reach it."""
    if direction not in (-1, 1):
        raise ValueError(f"direction={direction!r} must be -1 (left) or +1 (right)")
    p = physics.spec.pusher
    obj = physics.spec.objects[i]
    x_obj = float(physics.xy_m[i, 0])
    cart = physics.pusher_body
    if (x_obj - cart.position.x) * direction < 0:
        raise ControlError(
            f"cannot push {obj.name!r} {'right' if direction > 0 else 'left'}: the cart is on "
            "the wrong side of it"
        )
    contact_x = x_obj - direction * (p.width_m / 2 + obj.bound_radius_m + 0.03)
    a = physics.spec.arena
    lo, hi = a.inner_left_m + p.width_m / 2, a.inner_right_m - p.width_m / 2
    yield from pusher_to(physics, min(hi, max(lo, contact_x)))
    start = cart.position.x
    limit = int(PUSH_TIMEOUT_S * physics.spec.physics.frame_rate_hz)
    for _ in range(limit):
        moved = (cart.position.x - start) * direction
        x_cart = cart.position.x
        at_wall = not lo + 0.01 < x_cart + direction * 0.02 < hi - 0.01
        if moved >= distance_m or at_wall or physics.bin_index(physics.xy_m[i : i + 1])[0] >= 0:
            break
        physics.pusher_speed_cmd_mps = direction * PUSH_SPEED_MPS
        yield
    physics.pusher_speed_cmd_mps = 0.0
    for _ in range(limit):
        if abs(cart.velocity.x) < 0.02:
            break
        yield
