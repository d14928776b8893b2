"""How well the behaviour policies do: each executed in the physics closed loop, the generic
ones on unseen layouts, and the library's speedup of imitating new layouts.

A policy runs from the instance's start state placed in pymunk; after every action the internal
state is read back from the physics, snapped as the internal model snaps, and the policy acts
from there. It succeeds if the settled world's items read as the end state's: the cart is left
out, since a behaviour is the object's and the cart only its means. The speedup learns D from
scratch on each new layout's demonstration, with the library's guides leading correspond's A*
in the first `guided_iterations` (the action each item's guide takes for the behaviour it shows
at that slice, toward the place it is seen at after it, costs a tenth of D), against without.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from behaviours.encoding import generic_instances, generic_problem
from behaviours.instances import BehaviourInstance
from behaviours.library import Library, library_proposals
from behaviours.roles import PERFORMER
from behaviours.sarsa import Problem, QValues, Rollout, greedy_policy, greedy_rollout
from correspond.config import LearnConfig
from correspond.execute import ClosedLoopRun, execute_closed_loop
from correspond.internal_model import Simulator
from correspond.learn import Demonstration, learn
from correspond.run import Layout
from world.episode import Episode, png_frame


@dataclass(frozen=True)
class Attempt:
    """A policy for one instance executed in the physics, closed loop: after every action the
    internal state is read back from the physics and the policy acts from there."""

    rollout: Rollout  # the same policy followed in the internal model
    run: ClosedLoopRun
    reached: bool  # the settled world's items read as the end state's (the cart is the means)
    optimal: bool  # in the model, the policy stopped in the best STOP state
    frames_png: tuple[bytes, ...] = field(default=(), repr=False)  # kept only to be logged


def png_frames(episode: Episode) -> tuple[bytes, ...]:
    """The episode's camera frames as PNG files: what a log needs of them, a few KB each
    instead of the raw frames and masks."""
    return tuple(png_frame(frame) for frame in episode.frames)


def execute_behaviour(layout: Layout, inst: BehaviourInstance, problem: Problem,
                      values: QValues, max_steps: int, logged: bool = False) -> Attempt:
    """Run the greedy policy for `inst` (an instance in `layout`) in the physics, closed loop,
    from the instance's start state placed in pymunk; keep its frames (as PNG) if `logged`."""
    model = layout.model
    placed = Simulator(layout.spec, model.locations_x_m).scene_at(
        tuple(model.states[inst.start].tolist()), np.zeros(model.states.shape[1]))
    run = execute_closed_loop(placed, model, inst.start, greedy_policy(problem, values),
                              max_steps, layout.seed)
    rollout = greedy_rollout(problem, values, 0, max_steps)
    return Attempt(rollout, replace(run, episode=None),
                   run.final[1:] == tuple(model.states[inst.end, 1:].tolist()),
                   rollout.states[-1] == inst.end, png_frames(run.episode) if logged else ())


@dataclass(frozen=True)
class GenericTest:
    seed: int
    instances: tuple[BehaviourInstance, ...]
    attempts: tuple[Attempt, ...]

    @property
    def success(self) -> bool:
        return bool(self.attempts) and all(a.reached for a in self.attempts)


def evaluate_generic(layouts: Sequence[Layout], instances: Sequence[BehaviourInstance],
                     library: Library, max_steps: int) -> tuple[GenericTest, ...]:
    """Each layout's instances that the library has a policy for, performed by that entry's
    performer in the physics."""
    tests = []
    for k, layout in enumerate(layouts):
        mine = [i for i in instances if i.layout == k and library.get(*i.key)]
        attempts = []
        for inst, g in zip(mine, generic_instances(layouts, mine, PERFORMER), strict=True):
            entry = library.get(*inst.key)
            attempts.append(execute_behaviour(layout, inst, generic_problem([g]), entry.perform,
                                              max_steps))
        tests.append(GenericTest(layout.seed, tuple(mine), tuple(attempts)))
    return tuple(tests)


@dataclass(frozen=True)
class Imitation:
    """Learning D on one demonstration until exploitation earns reward 0."""

    nodes: int  # A* nodes expanded, both searches of every iteration run
    iterations: int  # iterations run: up to and including the first 0, else all of them
    solved: bool  # exploitation earned 0 (if not, both counts are lower bounds)


@dataclass(frozen=True)
class Speedup:
    """One new layout imitated from scratch and with the library guiding the search."""

    seed: int
    without: Imitation
    with_library: Imitation
    guided_reward: float  # the library-guided search's first policy, executed


def speedup_ratios(speedups: tuple[Speedup, ...]) -> tuple[float | None, float | None]:
    """(nodes, iterations) without the library over with it, summed over the new layouts; an
    imitation that never earned 0 counts what it spent (a lower bound on its cost)."""
    if not speedups:
        return None, None
    nodes = sum(s.without.nodes for s in speedups) / max(
        1, sum(s.with_library.nodes for s in speedups))
    iterations = (sum(s.without.iterations for s in speedups)
                  / sum(s.with_library.iterations for s in speedups))
    return nodes, iterations


def learn_until_solved(demo: Demonstration, iterations: int, rng: np.random.Generator,
                       torch_generator: torch.Generator,
                       guided_iterations: int | None = None) -> tuple[Imitation, float]:
    """Learn D on one demonstration until exploitation earns 0, for at most `iterations`, its
    proposals leading the first `guided_iterations`: (the cost of getting there, the reward of
    the first exploitation policy)."""
    _, history = learn([demo], LearnConfig(iterations=iterations, stop_after_solved=1), rng,
                       torch_generator, guided_iterations=guided_iterations)
    solved = history[-1].current_reward == 0.0
    return (Imitation(sum(r.nodes_expanded for r in history), len(history), solved),
            history[0].current_reward)


def measure_speedup(layout: Layout, library: Library, d_iterations: int, guided_iterations: int,
                    rng: np.random.Generator, torch_generator: torch.Generator) -> Speedup:
    """Nodes expanded and iterations until the executed policy earns reward 0 on a new layout:
    learning D from scratch, against the same learning with the library guiding the search for
    the first `guided_iterations`; if it has not earned 0 by then, the library is set aside
    and learning goes on with the same D, within the same `d_iterations`. Both learn from the
    generators' same states, so they start from the same D and draw the same noise: the
    library is all that differs."""
    plain = layout.as_demonstration()
    torch_state = torch_generator.get_state()
    without, _ = learn_until_solved(plain, d_iterations, copy.deepcopy(rng), torch_generator)
    torch_generator.set_state(torch_state)
    guided = replace(plain, proposals=library_proposals(library, layout.spec, layout.model,
                                                        layout.observed))
    with_library, reward = learn_until_solved(guided, d_iterations, rng, torch_generator,
                                              guided_iterations)
    return Speedup(layout.seed, without, with_library, reward)
