"""Behaviour instances (thesis ch. 6): where each observed change of an object's state starts and
ends in the pusher's internal model, and what stopping pays there.

For object k, every change of its state between slices j and j + 1 is an instance (label = the
behaviour it leaves slice j with). The start internal state is the A* state mapping under D at
slice j (the last path node at j); stopping in s pays -D(s, j + 1), and less than any such value
if another item has left its place (a behaviour is one object's). The end internal state is the
best STOP state: max over s within `max_steps` of the start of that reward - step_cost * steps,
over the states reached without another item leaving its place on the way (a path that moves
another item and happens to put it back is not that object's behaviour, and a performer, which
codes every such state as spoiled, could not follow it).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from behaviours.sarsa import MISSED_END, SarsaConfig
from correspond.features import match_items
from correspond.internal_model import InternalModel
from correspond.learn import Learner
from correspond.run import Layout
from correspond.search import astar
from world.vocabulary import Behaviour


@dataclass(frozen=True)
class BehaviourInstance:
    layout: int  # index into the layouts
    item: int  # spec order
    shape: str
    label: str
    start_slice: int
    start: int  # internal state
    end: int  # the best STOP state
    stop_reward: np.ndarray = field(repr=False)  # (S,) -D(s, start_slice + 1)
    moves_items: bool  # the end state has an item elsewhere than the start state does

    @property
    def key(self) -> tuple[str, str]:
        """The library key of the policy that performs it: (label, shape)."""
        return (self.label, self.shape)

    @property
    def changes_state(self) -> bool:
        """The mapping puts its end elsewhere than its start: there is something to perform."""
        return self.start != self.end


def mapped_states(model: InternalModel, cost: np.ndarray) -> np.ndarray:
    """(J,) the internal state the A* mapping holds when the demonstration leaves slice j."""
    path = astar(model.successors, cost, model.start).path
    mapping = np.empty(cost.shape[1], dtype=np.int64)
    for s, j in path:
        mapping[j] = s
    return mapping


def best_stop(successors: np.ndarray, start: int, stop_reward: np.ndarray,
              config: SarsaConfig, allowed: np.ndarray | None = None) -> int:
    """The state maximising stop_reward - step_cost * depth within max_steps (BFS), through
    the `allowed` states only (a (S,) bool mask; every state if None)."""
    depth = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if depth[s] == config.max_steps:
            continue
        for t in successors[s].tolist():
            if t not in depth and (allowed is None or allowed[t]):
                depth[t] = depth[s] + 1
                queue.append(t)
    return max(depth, key=lambda s: (stop_reward[s] - config.step_cost * depth[s], -depth[s]))


def own_states(model: InternalModel, start: int, item: int) -> np.ndarray:
    """The states that differ from `start` only in the cart and `item`: where a behaviour of
    that item can be under way."""
    others = [1 + i for i in range(model.states.shape[1] - 1) if i != item]
    return np.flatnonzero((model.states[:, others] == model.states[start, others]).all(axis=1))


def own_stop_reward(model: InternalModel, start: int, item: int, cost: np.ndarray) -> np.ndarray:
    """(S,) -D(s, end slice), and below every such value where another item left its place in
    `start`: a behaviour is one object's, so performing it must leave the others alone."""
    reward = -cost.astype(np.float64)
    moved = np.ones(len(reward), dtype=bool)
    moved[own_states(model, start, item)] = False
    reward[moved] = reward.min() - 1.0
    return reward


def distance_stop_reward(model: InternalModel, inst: BehaviourInstance) -> np.ndarray:
    """(S,) what stopping pays a policy that follows D: the instance's own `stop_reward`."""
    return inst.stop_reward


def items_stop_reward(model: InternalModel, inst: BehaviourInstance) -> np.ndarray:
    """(S,) what stopping pays a performer: 0 where the items lie as the end's, `MISSED_END`
    elsewhere, which is how its test judges it (`Attempt.reached`: the cart is the means). D
    has chosen the end (`best_stop`); its values elsewhere are not paid, because they are on a
    different scale in every layout and a generic table pools them."""
    items = model.states[:, 1:]
    return np.where((items == items[inst.end]).all(axis=1), 0.0, MISSED_END)


def behaviour_instances(k: int, layout: Layout, cost: np.ndarray,
                        config: SarsaConfig) -> list[BehaviourInstance]:
    """Every change of an object's observed state in layout k (module docstring), under the
    cost matrix D (S, J) of its demonstration."""
    observed, model = layout.observed, layout.model
    mapping = mapped_states(model, cost)
    track_of = match_items(layout.spec, observed)
    out = []
    for item, track in enumerate(track_of):
        for j in range(observed.n_slices - 1):
            code = int(observed.behaviour[j, track])
            if observed.state_index[j + 1, track] == observed.state_index[j, track] or code < 0:
                continue
            start = int(mapping[j])
            stop_reward = own_stop_reward(model, start, item, cost[:, j + 1])
            own = np.zeros(model.n_states, dtype=bool)
            own[own_states(model, start, item)] = True
            end = best_stop(model.successors, start, stop_reward, config, own)
            out.append(BehaviourInstance(
                layout=k, item=item, shape=layout.spec.objects[item].shape,
                label=Behaviour(code).name, start_slice=j, start=start, end=end,
                stop_reward=stop_reward,
                moves_items=bool((model.states[end, 1:] != model.states[start, 1:]).any()),
            ))
    return out


def layout_instances(layouts: Sequence[Layout], learner: Learner,
                     config: SarsaConfig) -> list[BehaviourInstance]:
    """The behaviour instances of every layout, under the learner's D."""
    out = []
    for k, layout in enumerate(layouts):
        cost = learner.cost_matrix(layout.as_demonstration().features)
        out += behaviour_instances(k, layout, cost, config)
    return out
