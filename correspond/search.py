"""A* over (internal state, observed index) pairs (thesis ch. 5, Fig. 5.2).

From node (s, j) the successors are (s', j) and (s', j + 1) for every action's successor s', and
(s, j + 1): the robot may act while the demonstration stays, act while it advances, or stay while
it advances. A node costs D(s, j); a path costs the sum over its nodes, start included. The goal
is any node at the last observed index. h = 0 unless a heuristic is given; `layer_min_heuristic`
is an admissible, consistent one built from the same cost matrix.

Plans hold no no-ops: an action whose successor is its own state (a drive to where the cart is, a
push that moves nothing) is never a move, since STAY reaches the same node at the same cost; and
among paths of equal cost the one with fewer robot actions wins, so STAY wins every tie.

`proposals` lets a behaviour library (`behaviours.library`) order the expansions: a move by an
action proposed at (s, j) costs (1 - guidance) D instead of D, so paths that follow known
behaviours are settled first and the search stops sooner when they lead to the goal, while every
other path stays open (the result is optimal for the discounted costs). Without proposals, or
where they return None or nothing, costs are D.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

LOGGED_TREE_NODES = 300  # the most search-tree nodes a recording draws per search
Heuristic = Sequence[float]  # per observed index j: a lower bound on the cost after j
Proposals = Callable[[int, int], Sequence[int] | None]  # (s, j) -> proposed actions
STAY = -1


@dataclass(frozen=True)
class SearchResult:
    """The cheapest state mapping found, and how the search got there.

    `path` lists the (internal state, observed index) nodes from the start to the goal;
    `actions[k]` is the action taken between path[k] and path[k + 1] (`STAY` when the robot
    stayed while the demonstration advanced). `tree` holds every edge (parent, child) the search
    settled, as ((s, j), (s', j')) pairs, for logging and for the learning update.
    """

    path: tuple[tuple[int, int], ...]
    actions: tuple[int, ...]
    cost: float  # the path's cost, proposed moves discounted
    nodes_expanded: int
    tree: tuple[tuple[tuple[int, int], tuple[int, int]], ...]

    def trimmed(self, max_nodes: int = LOGGED_TREE_NODES) -> SearchResult:
        """The same result with `tree` cut to the edges into the path's nodes and into the
        first `max_nodes` nodes settled off it: what a log draws, in a size that does not grow
        with the search."""
        on_path = set(self.path)
        off = [e for e in self.tree if e[1] not in on_path][:max_nodes]
        keep = set(off)
        tree = tuple(e for e in self.tree if e[1] in on_path or e in keep)
        return replace(self, tree=tree)

    @property
    def robot_actions(self) -> tuple[int, ...]:
        """The actions the robot executes (stays dropped)."""
        return tuple(a for a in self.actions if a != STAY)


def layer_min_heuristic(cost: np.ndarray) -> Heuristic:
    """h[j] = sum over later observed indices k > j of min_s D(s, k).

    Every path to the goal visits each later index at least once and pays at least the cheapest
    cost there, so h never overestimates; one step lowers it by at most its own cost, so it is
    consistent and A* settles each node once."""
    per_layer = cost.min(axis=0)
    return np.concatenate([np.cumsum(per_layer[::-1])[::-1][1:], [0.0]]).tolist()


def astar(
    successors: np.ndarray,
    cost: np.ndarray,
    start: int,
    heuristic: Heuristic | None = None,
    proposals: Proposals | None = None,
    guidance: float = 0.9,
    start_index: int = 0,
    edges: Edges | None = None,
) -> SearchResult:
    """Search from (start, start_index) to any (s, J - 1); a path costs (sum of D, robot
    actions), compared in that order.

    successors: (S, A) int array, successors[s, a] = s' or -1 where action a does not apply.
    cost: (S, J) array of D(s, j) >= 0.
    heuristic: per observed index j, a lower bound on the cost still to pay after (s, j).
    guidance: in [0, 1), how much cheaper a proposed move is.
    edges: `successor_edges(successors)` if the caller keeps it (`InternalModel.edges`), so
    that searches of one model do not rebuild it.
    """
    n_states, n_obs = cost.shape
    if successors.shape[0] != n_states:
        raise ValueError(
            f"successors has {successors.shape[0]} states but cost has {n_states}; "
            "both must describe the same internal model"
        )
    if not 0 <= start < n_states:
        raise ValueError(f"start={start} is outside [0, {n_states - 1}]")
    if n_obs < 1:
        raise ValueError("cost has no observed states; the demonstration must have at least one")
    if not 0 <= start_index < n_obs:
        raise ValueError(f"start_index={start_index} is outside [0, {n_obs - 1}], the observed "
                         "indices of cost")
    if not np.isfinite(cost).all() or (cost < 0).any():
        raise ValueError("cost must be finite and >= 0 (D is a distance)")
    if not 0.0 <= guidance < 1.0:
        raise ValueError(f"guidance={guidance} is outside [0, 1); 0.9 makes a proposed move "
                         "cost a tenth of D")
    h = [0.0] * n_obs if heuristic is None else list(heuristic)
    if len(h) != n_obs:
        raise ValueError(f"heuristic has {len(h)} values but cost has {n_obs} observed indices; "
                         "build it from the same cost (layer_min_heuristic)")
    keep = 1.0 - guidance
    if edges is None:
        edges = successor_edges(successors)
    elif edges.n_states != n_states:
        raise ValueError(f"edges has {edges.n_states} states but cost has {n_states}; both "
                         "must describe the same internal model")
    starts, child_acts = edges.starts, edges.actions
    child_base = edges.targets * n_obs + edges.advance  # a move's child at observed index 0
    d = cost.ravel()
    n_nodes = n_states * n_obs
    best = np.full(n_nodes, np.inf)
    n_acts = np.zeros(n_nodes, np.int64)  # robot actions on the best path found so far
    parent = np.full(n_nodes, -1, np.int64)
    via = np.full(n_nodes, STAY, np.int64)
    reached = []  # settled nodes other than the root, in the order they were settled
    root = start * n_obs + start_index
    best[root] = d[root]
    heap = [(float(d[root]) + h[start_index], float(d[root]), 0, root)]
    push, pop = heapq.heappush, heapq.heappop
    expanded = 0
    goal = -1
    last = n_obs - 1
    while heap:
        _, g, n, node = pop(heap)
        if best[node] == -np.inf:
            continue  # settled already
        best[node] = -np.inf  # settled: no later path looks better, the node is final
        expanded += 1
        if parent[node] >= 0:
            reached.append(node)
        s, j = divmod(node, n_obs)
        if j == last:
            goal, goal_cost = node, g
            break
        child = node + 1  # STAY: the demonstration advances, the robot does not act
        g2 = g + float(d[child])
        if g2 < best[child] or (g2 == best[child] and n < n_acts[child]):
            best[child], n_acts[child] = g2, n
            parent[child] = node
            via[child] = STAY
            push(heap, (g2 + h[j + 1], g2, n, child))
        lo, hi = 2 * starts[s], 2 * starts[s + 1]
        if lo == hi:
            continue
        # Every move, staying at j and advancing to j + 1, relaxed at once; a move costs D at
        # its child, a tenth of it (guidance 0.9) where it is proposed.
        children = child_base[lo:hi] + j
        a_moves = child_acts[lo:hi]
        step = d[children]
        if proposals is not None:
            proposed = {}
            for a in proposals(s, j) or ():
                if successors[s, a] >= 0:
                    proposed.setdefault(int(successors[s, a]), a)
            if proposed:
                targets = edges.targets[lo:hi]
                hit = np.isin(targets, list(proposed))
                a_moves = np.where(hit, [proposed.get(t, -1) for t in targets.tolist()],
                                   a_moves)
                step = step * np.where(hit, keep, 1.0)
        g2 = g + step
        n2 = n + 1
        known = best[children]
        better = g2 < known
        tie = g2 == known
        if tie.any():
            better |= tie & (n2 < n_acts[children])
        pick = better.nonzero()[0]
        if not pick.size:
            continue
        kids, g_kids = children[pick], g2[pick]
        best[kids] = g_kids
        n_acts[kids] = n2
        parent[kids] = node
        via[kids] = a_moves[pick]
        f_kids = g_kids + np.where(pick < (hi - lo) // 2, h[j], h[j + 1])
        for f, gk, kid in zip(f_kids.tolist(), g_kids.tolist(), kids.tolist(), strict=True):
            push(heap, (f, gk, n2, kid))
    if goal < 0:
        raise ValueError("no path reaches the last observed state")
    chain, actions = [goal], []
    while parent[chain[-1]] >= 0:
        actions.append(int(via[chain[-1]]))
        chain.append(int(parent[chain[-1]]))
    chain.reverse()
    actions.reverse()
    path = [divmod(n, n_obs) for n in chain]
    from_nodes = parent[reached].tolist()
    return SearchResult(
        path=tuple(path),
        actions=tuple(actions),
        cost=goal_cost,
        nodes_expanded=expanded,
        tree=tuple((divmod(p, n_obs), divmod(n, n_obs))
                   for p, n in zip(from_nodes, reached, strict=True)),
    )


def loss_augmented_cost(cost: np.ndarray, reference: Sequence[tuple[int, int]],
                        margin: float) -> np.ndarray:
    """Maximum margin planning's loss-augmented costs (Ratliff et al. 2006): D lowered by
    `margin` at every node (s, j) off the reference path (a Hamming loss per node), clamped at 0
    so that the search stays exact over costs >= 0. A* over these costs finds the path that most
    violates "the reference path is cheaper than every other by its loss"."""
    if margin < 0:
        raise ValueError(f"margin={margin} is below 0; the loss of leaving the reference path "
                         "must be >= 0 (0.1 is the default)")
    loss = np.full(cost.shape, float(margin))
    for s, j in reference:
        loss[s, j] = 0.0
    return np.maximum(cost - loss, 0.0)


@dataclass(frozen=True)
class Edges:
    """A model's moves as A* expands them, in compressed rows: state s's moves are its distinct
    successors other than itself, each with the first action reaching it, in action order
    (self-loops dropped: STAY is the no-op). They are listed twice: entries [2 starts[s],
    starts[s] + starts[s + 1]) keep the observed index (advance 0), the next ones, up to
    2 starts[s + 1], advance it (advance 1)."""

    starts: list[int]  # (S + 1,) where each state's moves begin, counted once
    actions: np.ndarray  # (2E,) int64
    targets: np.ndarray  # (2E,) int64
    advance: np.ndarray  # (2E,) int64, 0 or 1

    @property
    def n_states(self) -> int:
        return len(self.starts) - 1


def successor_edges(successors: np.ndarray) -> Edges:
    """The moves A* expands: per state, its distinct successors t >= 0, t != s, with the first
    action reaching each (many actions of a model coincide: a blocked drive, a failed push)."""
    succ = np.asarray(successors)
    n_states, n_actions = succ.shape
    order = np.argsort(succ, axis=1, kind="stable")
    targets = np.take_along_axis(succ, order, axis=1)
    first = np.ones(targets.shape, dtype=bool)
    first[:, 1:] = targets[:, 1:] != targets[:, :-1]
    first &= (targets >= 0) & (targets != np.arange(n_states)[:, None])
    actions = np.sort(np.where(first, order, n_actions), axis=1)
    reached = np.take_along_axis(succ, np.minimum(actions, n_actions - 1), axis=1)
    keep = actions < n_actions
    starts = np.concatenate([[0], np.cumsum(keep.sum(axis=1))])
    row = np.nonzero(keep)[0]
    k = np.arange(len(row))
    slots = np.concatenate((starts[row] + k, starts[row + 1] + k))  # first copy, second copy
    doubled = np.empty((3, 2 * len(row)), np.int64)
    doubled[:, slots] = np.stack([np.tile(actions[keep], 2), np.tile(reached[keep], 2),
                                  np.repeat([0, 1], len(row))])
    return Edges(starts.tolist(), *doubled)
