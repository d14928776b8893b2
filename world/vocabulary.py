"""The behaviour vocabulary and its written definitions, shared by ground truth and perception.

Ground truth fills `KinematicFacts` from physics state (contacts, joints, velocities);
perception fills the same record from tracks alone. `label_of` turns the facts into a label
with one rule set, so both sides mean the same thing by each word.

Rules, first match wins:
1. `carried`  - held by the demonstrator's grasp.
2. `pushed`   - touching the pusher robot during the frame.
3. `falling`  - airborne (touching nothing) and moving faster than `REST_SPEED_MPS`, with no
                impact since it left its support or the hand.
4. `bouncing` - an impact happened (a contact began while the object's own velocity along the
                contact normal exceeded `IMPACT_SPEED_MPS`) and the object has not yet settled
                (touching something with |vy| < `SETTLE_VY_MPS` for `SETTLE_FRAMES` frames).
5. `in_bin`   - centre inside a bin's container (and not falling or bouncing).
6. `resting`  - speed below `REST_SPEED_MPS` and spin below `REST_OMEGA_RADPS`.
7. `rolling`  - a ball moving with contact-point slip below `SLIP_SPEED_MPS` (v = -omega r).
8. `sliding`  - anything else moving on a support (blocks always slide; slipping balls).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Behaviour(IntEnum):
    resting = 0
    rolling = 1
    sliding = 2
    falling = 3
    bouncing = 4
    carried = 5
    pushed = 6
    in_bin = 7


BEHAVIOURS = tuple(b.name for b in Behaviour)

REST_SPEED_MPS = 0.03
REST_OMEGA_RADPS = 0.3
SLIP_SPEED_MPS = 0.08
IMPACT_SPEED_MPS = 0.5
SETTLE_VY_MPS = 0.15
SETTLE_FRAMES = 3


@dataclass(frozen=True)
class KinematicFacts:
    """What the rules need to know about one object in one frame."""

    speed_mps: float
    omega_radps: float
    slip_mps: float
    is_ball: bool
    carried: bool
    pushed: bool
    falling: bool
    bouncing: bool
    in_bin: bool


def label_of(f: KinematicFacts) -> Behaviour:
    """Apply the written rules above, in order."""
    if f.carried:
        return Behaviour.carried
    if f.pushed:
        return Behaviour.pushed
    if f.falling:
        return Behaviour.falling
    if f.bouncing:
        return Behaviour.bouncing
    if f.in_bin:
        return Behaviour.in_bin
    if f.speed_mps < REST_SPEED_MPS and abs(f.omega_radps) < REST_OMEGA_RADPS:
        return Behaviour.resting
    if f.is_ball and f.slip_mps < SLIP_SPEED_MPS:
        return Behaviour.rolling
    return Behaviour.sliding
