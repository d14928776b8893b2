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
Heuristic = Callable[[int, int], float]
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
    """h(s, j) = sum over later observed indices k > j of min_s D(s, k).

    Every path to the goal visits each later index at least once and pays at least the cheapest
    cost there, so h never overestimates; one step lowers it by at most its own cost, so it is
    consistent and A* settles each node once."""
    per_layer = cost.min(axis=0)
    tail = np.concatenate([np.cumsum(per_layer[::-1])[::-1][1:], [0.0]])
    tail_list = tail.tolist()
    return lambda s, j: tail_list[j]


def astar(
    successors: np.ndarray,
    cost: np.ndarray,
    start: int,
    heuristic: Heuristic | None = None,
    proposals: Proposals | None = None,
    guidance: float = 0.9,
    start_index: int = 0,
    edges: Sequence[Sequence[tuple[int, int]]] | None = None,
) -> SearchResult:
    """Search from (start, start_index) to any (s, J - 1); a path costs (sum of D, robot
    actions), compared in that order.

    successors: (S, A) int array, successors[s, a] = s' or -1 where action a does not apply.
    cost: (S, J) array of D(s, j) >= 0.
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
    h = heuristic
    keep = 1.0 - guidance
    if edges is None:
        edges = successor_edges(successors)
    elif len(edges) != n_states:
        raise ValueError(f"edges has {len(edges)} states but cost has {n_states}; both must "
                         "describe the same internal model")
    d = cost.ravel().tolist()
    n_nodes = n_states * n_obs
    best = [float("inf")] * n_nodes
    n_acts = [0] * n_nodes  # robot actions on the best path found so far
    parent = [-1] * n_nodes
    via = [STAY] * n_nodes
    settled = bytearray(n_nodes)
    reached = []  # settled nodes other than the root, in the order they were settled
    root = start * n_obs + start_index
    best[root] = d[root]
    heap = [(d[root] + (h(start, start_index) if h else 0.0), d[root], 0, root)]
    push, pop = heapq.heappush, heapq.heappop
    expanded = 0
    goal = -1
    last = n_obs - 1
    while heap:
        _, g, n, node = pop(heap)
        if settled[node]:
            continue
        settled[node] = 1
        expanded += 1
        if parent[node] >= 0:
            reached.append(node)
        s, j = divmod(node, n_obs)
        if j == last:
            goal = node
            break
        moves = edges[s]
        proposed: dict[int, int] = {}
        if proposals is not None:
            for a in proposals(s, j) or ():
                if successors[s, a] >= 0:
                    proposed.setdefault(int(successors[s, a]), a)
            moves = [(proposed.get(t, a), t) for a, t in moves]
        # Children: STAY, then every move staying at j, then every move advancing.
        child = node + 1
        if not settled[child]:
            g2 = g + d[child]
            if g2 < best[child] or (g2 == best[child] and n < n_acts[child]):
                best[child], n_acts[child] = g2, n
                parent[child] = node
                via[child] = STAY
                push(heap, (g2 + h(s, j + 1) if h else g2, g2, n, child))
        n2 = n + 1
        for step in (0, 1):
            for a, t in moves:
                child = t * n_obs + j + step
                if settled[child]:
                    continue
                g2 = g + (d[child] * keep if t in proposed else d[child])
                if g2 < best[child] or (g2 == best[child] and n2 < n_acts[child]):
                    best[child], n_acts[child] = g2, n2
                    parent[child] = node
                    via[child] = a
                    push(heap, (g2 + h(t, j + step) if h else g2, g2, n2, child))
    if goal < 0:
        raise ValueError("no path reaches the last observed state")
    chain, actions = [goal], []
    while parent[chain[-1]] >= 0:
        actions.append(via[chain[-1]])
        chain.append(parent[chain[-1]])
    chain.reverse()
    actions.reverse()
    path = [divmod(n, n_obs) for n in chain]
    return SearchResult(
        path=tuple(path),
        actions=tuple(actions),
        cost=best[goal],
        nodes_expanded=expanded,
        tree=tuple((divmod(parent[n], n_obs), divmod(n, n_obs)) for n in reached),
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


def successor_edges(successors: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per state, its distinct successors other than itself with the first action reaching each,
    (a, t) in action order: the moves A* expands (self-loops dropped: STAY is the no-op)."""
    return [[(a, t) for a, t in moves if t != s]
            for s, moves in enumerate(distinct_successors(successors))]


def distinct_successors(successors: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per state, its distinct successors t (>= 0) with the first action a reaching each, as
    (a, t) in action order: many actions of a model coincide (a blocked drive, a failed push)."""
    succ = np.asarray(successors)
    n_actions = succ.shape[1]
    order = np.argsort(succ, axis=1, kind="stable")
    targets = np.take_along_axis(succ, order, axis=1)
    first = np.ones(targets.shape, dtype=bool)
    first[:, 1:] = targets[:, 1:] != targets[:, :-1]
    first &= targets >= 0
    actions = np.sort(np.where(first, order, n_actions), axis=1)
    reached = np.take_along_axis(succ, np.minimum(actions, n_actions - 1), axis=1)
    counts = first.sum(axis=1).tolist()
    return [list(zip(a[:c], t[:c], strict=True))
            for a, t, c in zip(actions.tolist(), reached.tolist(), counts, strict=True)]
