"""Reward-driven learning of the distance function (thesis ch. 5, Algorithm 2.1).

Each iteration, for every demonstration k: search with the current D (exploitation) and with D
plus Gaussian noise (exploration); execute both policies in the physics and reward them. Then D
is pulled toward the better policy's search and pushed away from the worse one, scaled by the
reward difference and normalised by the spread of rewards across the batch:

    Delta_i = sum_k (Delta_ki + eps) (R_k - R~_k) / max(|max R - min R~|, |max R~ - min R|)

`update="thesis"` regresses D toward those per-node targets (better-path nodes below the worse
path's cheapest exclusive node, worse-path nodes and the better path's siblings above the better
path, each by the margin eps). `update="ranking"` is a pairwise ranking hinge asking the better
path to cost less than the worse one by eps. `update="mmp"` is maximum margin planning (Ratliff,
Bagnell and Zinkevich 2006): the better path is the reference; a loss-augmented A* (D lowered by
eps at every node off the reference, `correspond.search.loss_augmented_cost`) finds the most
violating path y*, and a subgradient step moves D's parameters theta by

    theta <- theta - alpha_t (w (grad sum_ref D - grad sum_y* D) + lambda theta),
    alpha_t = mmp_step_size / sqrt(t + 1),

repeated `train_steps` times with a fresh loss-augmented search each (fewer once y* is the
reference: the margin holds). The worse path plays no part in it. `update="none"` leaves D as
it starts (a fixed random D, or the hand-made one of `LearnConfig.distance`): an ablation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from correspond.config import LearnConfig
from correspond.distance import DistanceNet, HandDistance
from correspond.execute import execute_policy
from correspond.features import FeatureSet, feature_set, pair_features
from correspond.internal_model import InternalModel
from correspond.search import (
    Proposals,
    SearchResult,
    astar,
    layer_min_heuristic,
    loss_augmented_cost,
)
from observe.model import DemonstrationModel
from world.errors import ImitateError
from world.spec import SceneSpec


@dataclass(frozen=True)
class Demonstration:
    """One demonstration to learn from: its scene, the robot's model of it, what was seen, and
    optionally the actions a behaviour library proposes at each search node."""

    spec: SceneSpec
    model: InternalModel
    observed: DemonstrationModel
    features: FeatureSet = field(repr=False)
    proposals: Proposals | None = field(default=None, repr=False)

    @classmethod
    def build(cls, spec: SceneSpec, model: InternalModel, observed: DemonstrationModel,
              proposals: Proposals | None = None):
        return cls(spec, model, observed, feature_set(spec, model, observed), proposals)


@dataclass(frozen=True)
class IterationRecord:
    iteration: int
    current_reward: float  # mean over demonstrations
    new_reward: float
    nodes_expanded: int
    current: tuple[SearchResult, ...] = field(repr=False)
    new: tuple[SearchResult, ...] = field(repr=False)
    current_rewards: tuple[float, ...] = ()
    new_rewards: tuple[float, ...] = ()

    def trimmed(self) -> IterationRecord:
        """The record with its searches' trees cut to what a log draws (`SearchResult.trimmed`),
        so a history's memory does not grow with the searches' size."""
        return replace(self, current=tuple(r.trimmed() for r in self.current),
                       new=tuple(r.trimmed() for r in self.new))


class Learner:
    """Holds D and the per-demonstration reward cache (physics is deterministic, so a policy's
    reward is computed once)."""

    def __init__(
        self,
        demos: list[Demonstration],
        config: LearnConfig,
        rng: np.random.Generator,
        torch_generator: torch.Generator,
    ):
        if not demos:
            raise ImitateError("learning needs at least one demonstration")
        config = config.validate()
        sizes = {d.features.pair_size_with(config.difference_features) for d in demos}
        if len(sizes) != 1:
            raise ImitateError("all demonstrations must have the same number of items")
        self.demos = demos
        self.config = config
        self.rng = rng
        self.net = (HandDistance() if config.distance == "hand" else
                    DistanceNet(sizes.pop(), torch_generator, config.hidden,
                                config.difference_features))
        self.optimiser = (None if config.update == "none" else
                          torch.optim.Adam(self.net.parameters(), lr=config.learning_rate))
        self._rewards: dict[tuple[int, tuple[int, ...]], float] = {}

    def cost_matrix(self, features: FeatureSet) -> np.ndarray:
        """D (S, J) between every internal state and every observed slice of `features`."""
        return self.net.matrix(features)

    def reward(self, k: int, result: SearchResult) -> float:
        key = (k, result.robot_actions)
        if key not in self._rewards:
            d = self.demos[k]
            self._rewards[key] = execute_policy(d.spec, d.model, result.robot_actions, 0,
                                                render=False)[1]
        return self._rewards[key]

    def search(self, k: int, noisy: bool, guided: bool = True,
               cost: np.ndarray | None = None) -> SearchResult:
        """A* under D (plus noise if `noisy`), led by the demonstration's proposals if it has
        them and `guided`, and by the layer-minimum heuristic if the config asks for it;
        `cost` is D's matrix for demonstration k if the caller has it (it is not changed)."""
        d = self.demos[k]
        cost = self.cost_matrix(d.features) if cost is None else cost
        if noisy:
            sigma = self.config.exploration_sigma * float(cost.std() + 1e-6)
            cost = np.maximum(cost + self.rng.normal(0.0, sigma, size=cost.shape), 0.0)
        heuristic = layer_min_heuristic(cost) if self.config.layer_heuristic else None
        return astar(d.model.successors, cost, d.model.start, heuristic=heuristic,
                     proposals=d.proposals if guided else None, edges=d.model.edges)

    def step(self, iteration: int, guided: bool = True) -> IterationRecord:
        costs = [self.cost_matrix(d.features) for d in self.demos]  # D is the same for both
        current = tuple(self.search(k, False, guided, costs[k]) for k in range(len(self.demos)))
        new = tuple(self.search(k, True, guided, costs[k]) for k in range(len(self.demos)))
        r_cur = np.array([self.reward(k, r) for k, r in enumerate(current)])
        r_new = np.array([self.reward(k, r) for k, r in enumerate(new)])
        self.update(current, new, r_cur, r_new)
        return IterationRecord(
            iteration=iteration,
            current_reward=float(r_cur.mean()),
            new_reward=float(r_new.mean()),
            nodes_expanded=int(sum(r.nodes_expanded for r in current + new)),
            current=current,
            new=new,
            current_rewards=tuple(float(x) for x in r_cur),
            new_rewards=tuple(float(x) for x in r_new),
        )

    def update(self, current, new, r_cur: np.ndarray, r_new: np.ndarray) -> None:
        if self.config.update == "none":
            return
        spread = max(abs(r_new.max() - r_cur.min()), abs(r_cur.max() - r_new.min()))
        if spread <= 1e-9:
            return
        weights = (r_new - r_cur) / spread
        terms = []
        for k, w in enumerate(weights):
            if abs(w) < 1e-9 or current[k].path == new[k].path:
                continue
            better, worse = (new[k], current[k]) if w > 0 else (current[k], new[k])
            terms.append((k, better, worse, abs(float(w))))
        if not terms:
            return
        if self.config.update == "thesis":
            self._thesis_update(terms)
        elif self.config.update == "ranking":
            self._ranking_update(terms)
        else:
            self._mmp_update(terms)

    def _targets(self, k: int, better: SearchResult, worse: SearchResult, w: float):
        """Per-node changes Delta_ki toward the better policy: (states, slices, target D,
        group) with group 0 = better path, 1 = worse path only, 2 = the better path's siblings."""
        fs = self.demos[k].features
        eps = self.config.margin
        best_nodes = list(dict.fromkeys(better.path))
        on_path = set(best_nodes)
        worse_only = [n for n in dict.fromkeys(worse.path) if n not in on_path]
        siblings = list(
            dict.fromkeys(c for p, c in better.tree if p in on_path and c not in on_path)
        )
        siblings = [n for n in siblings if n not in set(worse_only)]
        nodes = best_nodes + worse_only + siblings
        group = np.array([0] * len(best_nodes) + [1] * len(worse_only) + [2] * len(siblings))
        states = np.array([n[0] for n in nodes])
        slices = np.array([n[1] for n in nodes])
        with torch.no_grad():
            d = self.net.pairs(fs, states, slices).numpy().astype(np.float64)
        best_d = d[group == 0]
        delta = np.zeros(len(nodes))
        if (group == 1).any():
            delta[group == 0] = np.minimum(0.0, d[group == 1].min() - eps - best_d)
        delta[group > 0] = np.maximum(0.0, best_d.max() + eps - d[group > 0])
        target = np.maximum(0.0, d + self.config.step_fraction * w * delta)
        return states, slices, target, group

    def _thesis_update(self, terms) -> None:
        """Regress D toward the targets; each group weighs the same whatever its size, so the
        many siblings do not drown the few nodes of the better path."""
        batches = []
        for k, b, wr, w in terms:
            s, j, t, g = self._targets(k, b, wr, w)
            weight = np.zeros(len(g))
            for grp in np.unique(g):
                weight[g == grp] = 1.0 / (g == grp).sum()
            x = torch.as_tensor(pair_features(self.demos[k].features, s, j,
                                              self.net.differences), dtype=torch.float32)
            batches.append((x, torch.as_tensor(t, dtype=torch.float32),
                            torch.as_tensor(weight, dtype=torch.float32)))
        for _ in range(self.config.train_steps):  # the pairs' features computed once, above
            self.optimiser.zero_grad()
            loss = sum((wt * (self.net(x) - t) ** 2).sum() for x, t, wt in batches)
            loss.backward()
            self.optimiser.step()

    def _ranking_update(self, terms) -> None:
        eps = self.config.margin
        for _ in range(self.config.train_steps):
            self.optimiser.zero_grad()
            loss = 0.0
            for k, better, worse, w in terms:
                fs = self.demos[k].features
                b = np.array(better.path)
                wr = np.array(worse.path)
                cost_b = self.net.pairs(fs, b[:, 0], b[:, 1]).sum()
                cost_w = self.net.pairs(fs, wr[:, 0], wr[:, 1]).sum()
                loss = loss + w * torch.relu(eps + cost_b - cost_w)
            loss.backward()
            self.optimiser.step()

    def loss_augmented_search(self, k: int, reference: SearchResult) -> tuple[SearchResult, float]:
        """A* from the start under D lowered by the margin off `reference`'s path, and by how
        much the reference's summed D exceeds that path's loss-augmented cost (>= 0; 0 when the
        reference wins by its loss)."""
        d = self.demos[k]
        cost = self.cost_matrix(d.features)
        augmented = loss_augmented_cost(cost, reference.path, self.config.margin)
        heuristic = layer_min_heuristic(augmented) if self.config.layer_heuristic else None
        worst = astar(d.model.successors, augmented, d.model.start, heuristic=heuristic,
                      edges=d.model.edges)
        ref = np.array(reference.path)
        return worst, float(cost[ref[:, 0], ref[:, 1]].sum()) - worst.cost

    def _mmp_update(self, terms) -> None:
        params = list(self.net.parameters())
        lam = self.config.regularisation
        for t in range(self.config.train_steps):
            violating = []
            for k, better, _, w in terms:
                worst, violation = self.loss_augmented_search(k, better)
                if violation > 1e-9:
                    violating.append((k, better, worst, w))
            if not violating:
                return
            for p in params:
                p.grad = None
            loss = 0.0
            for k, better, worst, w in violating:
                fs = self.demos[k].features
                ref, y = np.array(better.path), np.array(worst.path)
                loss = loss + w * (self.net.pairs(fs, ref[:, 0], ref[:, 1]).sum()
                                   - self.net.pairs(fs, y[:, 0], y[:, 1]).sum())
            loss.backward()
            alpha = self.config.mmp_step_size / np.sqrt(t + 1.0)
            with torch.no_grad():
                for p in params:
                    p -= alpha * (p.grad + lam * p)


def learn(
    demos: list[Demonstration],
    config: LearnConfig,
    rng: np.random.Generator,
    torch_generator: torch.Generator,
    on_iteration: Callable[[IterationRecord], None] | None = None,
    guided_iterations: int | None = None,
) -> tuple[Learner, list[IterationRecord]]:
    """Run `config.iterations` learning iterations (fewer with `stop_after_solved`); the
    demonstrations' proposals lead the search in the first `guided_iterations` (all if None),
    after which learning goes on with the same D and no guide."""
    learner = Learner(demos, config, rng, torch_generator)
    history: list[IterationRecord] = []
    solved_run = 0
    for i in range(config.iterations):
        record = learner.step(i, guided_iterations is None or i < guided_iterations)
        history.append(record.trimmed())
        if on_iteration is not None:
            on_iteration(record)
        solved_run = solved_run + 1 if record.current_reward == 0.0 else 0
        if config.stop_after_solved and solved_run >= config.stop_after_solved:
            break
    return learner, history
