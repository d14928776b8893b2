"""A* over state pairs: optimal against scipy's Dijkstra on the expanded graph, valid mappings."""

from __future__ import annotations

import heapq

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from correspond.search import STAY, astar, layer_min_heuristic, loss_augmented_cost


def random_model(rng: np.random.Generator, n_states: int, n_actions: int, n_obs: int):
    successors = rng.integers(0, n_states, size=(n_states, n_actions))
    successors[rng.random(successors.shape) < 0.3] = -1
    cost = rng.random((n_states, n_obs))
    return successors, cost


def reference_cost(successors: np.ndarray, cost: np.ndarray, start: int) -> float:
    """Shortest node-weighted path on the explicit (s, j) graph, by scipy's Dijkstra."""
    n_states, n_obs = cost.shape
    rows, cols, weights = [], [], []
    for s in range(n_states):
        for j in range(n_obs):
            children = {(t, j) for t in successors[s] if t >= 0}
            if j + 1 < n_obs:
                children |= {(t, j + 1) for t in successors[s] if t >= 0} | {(s, j + 1)}
            for t, k in children:
                rows.append(s * n_obs + j)
                cols.append(t * n_obs + k)
                weights.append(cost[t, k] + 1e-12)
    graph = csr_matrix((weights, (rows, cols)), shape=(n_states * n_obs,) * 2)
    dist = dijkstra(graph, indices=start * n_obs)
    return float(dist[n_obs - 1 :: n_obs].min() + cost[start, 0])


@pytest.mark.parametrize("seed", range(8))
def test_astar_finds_the_optimal_mapping(seed):
    rng = np.random.default_rng(seed)
    successors, cost = random_model(rng, 30, 4, 6)
    result = astar(successors, cost, start=0)
    assert result.cost == pytest.approx(reference_cost(successors, cost, 0), abs=1e-6)
    with_h = astar(successors, cost, start=0, heuristic=layer_min_heuristic(cost))
    assert with_h.cost == pytest.approx(result.cost, abs=1e-9)
    assert with_h.nodes_expanded <= result.nodes_expanded


def test_mapping_obeys_the_thesis_constraints():
    rng = np.random.default_rng(42)
    successors, cost = random_model(rng, 50, 5, 8)
    result = astar(successors, cost, start=3)
    assert result.path[0] == (3, 0) and result.path[-1][1] == 7
    assert result.cost == pytest.approx(sum(cost[s, j] for s, j in result.path))
    for (s, j), (t, k), a in zip(result.path[:-1], result.path[1:], result.actions, strict=True):
        assert k - j in (0, 1), "time never moves backwards and no observed state is skipped"
        if a == STAY:
            assert t == s and k == j + 1
        else:
            assert successors[s, a] == t
    assert all(child in dict.fromkeys(c for _, c in result.tree) for child in result.path[1:])


def test_cheap_route_is_preferred_over_staying():
    successors = np.array([[1], [2], [2]])
    cost = np.array([[0.0, 5.0, 5.0], [5.0, 0.0, 5.0], [5.0, 5.0, 0.0]])
    result = astar(successors, cost, start=0)
    assert result.path == ((0, 0), (1, 1), (2, 2))
    assert result.robot_actions == (0, 0)


def test_bad_inputs_are_rejected():
    successors, cost = random_model(np.random.default_rng(0), 5, 2, 3)
    with pytest.raises(ValueError, match="start=9"):
        astar(successors, cost, start=9)
    with pytest.raises(ValueError, match=">= 0"):
        astar(successors, -cost, start=0)
    with pytest.raises(ValueError, match="same internal model"):
        astar(successors[:3], cost, start=0)


def test_proposals_that_open_every_action_change_nothing():
    successors, cost = random_model(np.random.default_rng(5), 40, 4, 7)
    plain = astar(successors, cost, start=0)
    guided = astar(successors, cost, start=0, proposals=lambda s, j: None)
    assert guided.path == plain.path and guided.nodes_expanded == plain.nodes_expanded


def test_proposed_moves_are_settled_first_and_cost_less():
    rng = np.random.default_rng(11)
    successors, cost = random_model(rng, 60, 6, 8)
    successors[:, 0] = (np.arange(60) + 1) % 60  # action 0 always applies: a chain
    plain = astar(successors, cost, start=0)
    guided = astar(successors, cost, start=0, proposals=lambda s, j: [0])
    assert guided.nodes_expanded < plain.nodes_expanded
    assert guided.actions.count(0) > plain.actions.count(0)
    discounted = sum(cost[s, j] * (0.1 if a == 0 else 1.0)
                     for (s, j), a in zip(guided.path[1:], guided.actions, strict=True))
    assert guided.cost == pytest.approx(cost[0, 0] + discounted)
    nothing = astar(successors, cost, start=0, proposals=lambda s, j: [])
    assert nothing.path == plain.path and nothing.cost == pytest.approx(plain.cost)
    with pytest.raises(ValueError, match="guidance=1"):
        astar(successors, cost, start=0, guidance=1.0)


def test_a_trimmed_result_keeps_its_path_and_the_first_nodes_off_it():
    rng = np.random.default_rng(1)
    successors = rng.integers(0, 60, size=(60, 5))
    result = astar(successors, rng.random((60, 8)), 0)
    small = result.trimmed(10)
    assert small.path == result.path and small.actions == result.actions
    assert len(small.tree) < len(result.tree)
    on_path = set(result.path)
    assert [e for e in small.tree if e[1] not in on_path] == [
        e for e in result.tree if e[1] not in on_path][:10]
    assert {c for _, c in small.tree} >= on_path - {result.path[0]}


def test_stay_wins_a_tie_with_a_self_loop():
    # Action 0 of state 0 leads back to state 0 (a drive to where the cart is): executing it
    # reaches the same node at the same cost as staying, so the plan must stay.
    successors = np.array([[0, 1], [1, 1]])
    cost = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    result = astar(successors, cost, start=0)
    assert result.path == ((0, 0), (0, 1), (0, 2))
    assert result.actions == (STAY, STAY) and result.robot_actions == ()


def test_among_equal_costs_the_path_with_fewer_actions_wins():
    # 0 -> 1 -> 2 and 0 -> 2 reach state 2 at the same cost (state 1 costs 0): the direct
    # drive wins.
    successors = np.array([[1, 2], [2, 2], [2, 2]])
    cost = np.array([[1.0, 1.0, 1.0], [0.0, 9.0, 9.0], [0.0, 0.0, 0.0]])
    result = astar(successors, cost, start=0)
    assert result.cost == pytest.approx(1.0)
    assert result.robot_actions == (1,)


@pytest.mark.parametrize("seed", range(4))
def test_no_plan_holds_a_no_op(seed):
    rng = np.random.default_rng(seed)
    successors, cost = random_model(rng, 30, 6, 8)
    successors[:, 0] = np.arange(30)  # every state has a self-loop
    result = astar(successors, cost, start=0)
    for (s, _), a in zip(result.path, result.actions, strict=False):
        assert a == STAY or successors[s, a] != s
    assert result.cost == pytest.approx(reference_cost(successors, cost, 0), abs=1e-6)


def test_a_search_can_start_at_a_later_observed_index():
    rng = np.random.default_rng(3)
    successors, cost = random_model(rng, 20, 4, 6)
    result = astar(successors, cost, start=4, start_index=3)
    assert result.path[0] == (4, 3) and result.path[-1][1] == 5
    with pytest.raises(ValueError, match="start_index=6"):
        astar(successors, cost, start=0, start_index=6)


def node_children(successors: np.ndarray, n_obs: int, s: int, j: int) -> set[tuple[int, int]]:
    """The thesis's moves from (s, j), written out again: act and stay, act and advance, stay
    and advance."""
    targets = {int(t) for t in successors[s] if t >= 0}
    children = {(t, j) for t in targets}
    if j + 1 < n_obs:
        children |= {(t, j + 1) for t in targets} | {(s, j + 1)}
    return children - {(s, j)}


def brute_force_loss_augmented(successors, cost, start, reference, margin) -> float:
    """The cheapest loss-augmented path cost by enumerating every simple path from (start, 0)
    to the last observed index (costs are >= 0, so a cycle never helps)."""
    n_obs = cost.shape[1]
    on_ref = set(reference)

    def node_cost(node):
        s, j = node
        return max(cost[s, j] - (0.0 if node in on_ref else margin), 0.0)

    best = float("inf")
    stack = [((start, 0), node_cost((start, 0)), frozenset([(start, 0)]))]
    while stack:
        node, g, seen = stack.pop()
        if node[1] == n_obs - 1:
            best = min(best, g)
            continue
        for child in node_children(successors, n_obs, *node):
            if child not in seen:
                stack.append((child, g + node_cost(child), seen | {child}))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_loss_augmented_search_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    successors, cost = random_model(rng, 4, 2, 3)
    reference = astar(successors, cost, start=0).path
    for margin in (0.0, 0.3, 2.0):
        augmented = loss_augmented_cost(cost, reference, margin)
        result = astar(successors, augmented, start=0)
        assert result.cost == pytest.approx(
            brute_force_loss_augmented(successors, cost, 0, reference, margin), abs=1e-9)
        assert result.cost == pytest.approx(sum(augmented[s, j] for s, j in result.path))
    # Off the reference every node is cheaper by the margin (down to 0), on it as cheap as D.
    augmented = loss_augmented_cost(cost, reference, 0.3)
    on_ref = np.zeros(cost.shape, dtype=bool)
    on_ref[tuple(np.array(reference).T)] = True
    assert np.array_equal(augmented[on_ref], cost[on_ref])
    assert np.allclose(augmented[~on_ref], np.maximum(cost[~on_ref] - 0.3, 0.0))
    with pytest.raises(ValueError, match="margin=-1"):
        loss_augmented_cost(cost, reference, -1.0)



def node_by_node_astar(successors, cost, start, heuristic=None, proposals=None, guidance=0.9):
    """The search written plainly, one child at a time (the form it had before it was
    vectorised): the oracle the vectorised relaxation must match move for move."""
    n_obs = cost.shape[1]
    h = [0.0] * n_obs if heuristic is None else list(heuristic)
    moves_of = []
    for s, row in enumerate(successors.tolist()):
        first = {}
        for a, t in enumerate(row):
            if t >= 0 and t != s:
                first.setdefault(t, a)
        moves_of.append(sorted((a, t) for t, a in first.items()))
    d = cost.ravel().tolist()
    best = [float("inf")] * len(d)
    n_acts, parent, via = [0] * len(d), [-1] * len(d), [STAY] * len(d)
    settled, reached = bytearray(len(d)), []
    root = start * n_obs
    best[root] = d[root]
    heap = [(d[root] + h[0], d[root], 0, root)]
    while heap:
        _, g, n, node = heapq.heappop(heap)
        if settled[node]:
            continue
        settled[node] = 1
        if parent[node] >= 0:
            reached.append(node)
        s, j = divmod(node, n_obs)
        if j == n_obs - 1:
            break
        proposed = {}
        for a in (proposals(s, j) or ()) if proposals else ():
            if successors[s, a] >= 0:
                proposed.setdefault(int(successors[s, a]), a)
        moves = [(proposed.get(t, a), t) for a, t in moves_of[s]]
        candidates = [(node + 1, STAY, n, d[node + 1], j + 1)]
        for jj in (j, j + 1):
            candidates += [(t * n_obs + jj, a, n + 1,
                            d[t * n_obs + jj] * (1 - guidance) if t in proposed
                            else d[t * n_obs + jj], jj) for a, t in moves]
        for child, a, n2, c, jj in candidates:
            g2 = g + c
            if not settled[child] and (g2 < best[child]
                                       or (g2 == best[child] and n2 < n_acts[child])):
                best[child], n_acts[child], parent[child], via[child] = g2, n2, node, a
                heapq.heappush(heap, (g2 + h[jj], g2, n2, child))
    chain = [node]
    while parent[chain[-1]] >= 0:
        chain.append(parent[chain[-1]])
    return ([divmod(x, n_obs) for x in reversed(chain)],
            [(divmod(parent[x], n_obs), divmod(x, n_obs)) for x in reached], best[node])


@pytest.mark.parametrize("seed", range(12))
def test_vectorised_search_matches_the_node_by_node_one(seed):
    """Path, cost and settled tree, ties included: costs on a coarse grid (many equal sums)
    with zeros, self-loops and actions reaching the same state, proposals at some nodes, with
    and without the heuristic."""
    rng = np.random.default_rng(seed)
    successors, cost = random_model(rng, 40, 6, 7)
    loops = rng.random(40) < 0.2
    successors[loops, 0] = np.flatnonzero(loops)
    successors[:, 5] = np.where(rng.random(40) < 0.5, successors[:, 4], successors[:, 5])
    cost = np.round(cost * 2) / 2
    chosen = rng.random((40, 7)) < 0.2

    def proposals(s, j):
        return np.flatnonzero(successors[s] >= 0)[-2:].tolist() if chosen[s, j] else None

    for heuristic in (None, layer_min_heuristic(cost)):
        for props in (None, proposals):
            result = astar(successors, cost, 0, heuristic=heuristic, proposals=props)
            path, tree, total = node_by_node_astar(successors, cost, 0, heuristic, props)
            assert (list(result.path), list(result.tree), result.cost) == (path, tree, total)
