"""The pusher's internal model: an MDP it builds by trying its own controllers in the physics.

States are discrete: the cart's floor location and, per item, a floor location or a bin
(`n_locations + k` is bin k). Actions are the cart's primitives: drive to location l, and push
the nearest item on the left or right by one or two location spacings. Breadth-first from the
start state, every (state, action) is run in pymunk from a canonical placement of that state and
the outcome is read back by snapping the physics to the grid, so failed or overshooting pushes
are recorded as they happen. Repeated trials with small position perturbations give outcome
probabilities; `successors` keeps the most likely one.

An outcome simulated once is reused for every state that agrees on what it can depend on
(`reuse_key`): the cart's location and the place the canonical placement gives the cart (an
item behind the cart can shift it), the action, and the items that can take part. Items in a
bin lie below the floor, where the cart cannot touch them; an item behind the cart, farther
than `NEAR_M` from it, is not reached by a push away from it, nor any item behind by a drive
away from it. `verify_model` re-simulates sampled pairs directly to check that reuse gives
what direct simulation gives.

Exploration goes breadth-first one level at a time, each level's new simulations fanned out
on the engine in force (`world.engine`), so the model does not depend on the number of
workers. Reuse pays most where the state is a product of independent parts: a 3-item
standard layout simulates about half of its (state, action) pairs, the `thesis` preset's
seed-0 model (18,604 states, 64 actions) 1 in 17 of them (68,848 simulations, 864 CPU seconds
on the shared machine; figures in docs/results.md).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from correspond.config import MAX_LOCATIONS, InternalModelConfig
from correspond.search import Edges, successor_edges
from world.controllers import ControlError, pusher_push, pusher_to
from world.engine import Engine, chunks, current_engine
from world.errors import CorruptFile, EnvironmentFailure, ImitateError
from world.files import read_npz_checked, write_npz_atomic
from world.physics import Physics
from world.spec import SceneSpec

MODEL_VERSION = 3  # part of the cache key: bump when exploration or snapping changes
CACHE_FORMAT = 2  # part of the cache key: bump when the cache file's layout changes
NEAR_M = 0.6
SETTLE_S = 3.0
SETTLE_SPEED_MPS = 0.02
ACTION_TIMEOUT_S = 12.0
log = logging.getLogger("imitate")


@dataclass(frozen=True)
class InternalModel:
    """states[s] = [cart location, item 0 place, item 1 place, ...]; a place >= n_locations is a
    bin. successors[s, a] is the most likely next state; outcomes[(s, a)] lists (s', p)."""

    locations_x_m: np.ndarray  # (L,) item places on the floor
    cart_x_m: np.ndarray  # (L,) the same places within the cart's reach
    bin_x_m: np.ndarray  # (B,)
    object_names: tuple[str, ...]
    action_names: tuple[str, ...]
    states: np.ndarray  # (S, 1 + N) int16
    successors: np.ndarray  # (S, A) int32
    probabilities: np.ndarray  # (S, A) float32, probability of successors[s, a]
    start: int
    simulations: int

    @property
    def n_states(self) -> int:
        return self.states.shape[0]

    @cached_property
    def edges(self) -> Edges:
        """`successor_edges` of the model, kept for its searches."""
        return successor_edges(self.successors)

    @cached_property
    def index(self) -> dict[tuple[int, ...], int]:
        """State (cart, places...) -> its row in `states`."""
        return {tuple(row): i for i, row in enumerate(self.states.tolist())}

    @property
    def n_locations(self) -> int:
        return len(self.locations_x_m)

    def place_x_m(self, place: np.ndarray) -> np.ndarray:
        """x of a location index or a bin index (n_locations + k)."""
        xs = np.concatenate([self.locations_x_m, self.bin_x_m])
        return xs[np.asarray(place)]


def action_names(n_locations: int) -> tuple[str, ...]:
    moves = tuple(f"move_{i}" for i in range(n_locations))
    return moves + ("push_left_1", "push_right_1", "push_left_2", "push_right_2")


def floor_locations(spec: SceneSpec, n: int) -> np.ndarray:
    """n places evenly spread over the floor between the walls, where items can lie."""
    a = spec.arena
    margin = max(o.bound_radius_m for o in spec.objects) + 0.005
    return np.linspace(a.inner_left_m + margin, a.inner_right_m - margin, n)


def cart_locations(spec: SceneSpec, locations: np.ndarray) -> np.ndarray:
    """The cart's place for each location: the same x, clipped to where the cart fits."""
    a, p = spec.arena, spec.pusher
    margin = p.width_m / 2 + 0.01
    return np.clip(locations, a.inner_left_m + margin, a.inner_right_m - margin)


def _over_pit(spec: SceneSpec, x_m: float, margin_m: float) -> bool:
    return any(b.left_m - margin_m < x_m < b.right_m + margin_m for b in spec.bins)


class Simulator:
    """Places a discrete state in pymunk, runs one primitive, snaps the result back."""

    def __init__(self, spec: SceneSpec, locations: np.ndarray):
        self.spec = spec
        self.loc = locations
        self.cart = cart_locations(spec, locations)
        self.n_loc = len(locations)
        self.item_ok = np.array(
            [not _over_pit(spec, x, max(o.bound_radius_m for o in spec.objects)) for x in locations]
        )
        self.spacing_m = float(locations[1] - locations[0])
        self.runs = 0

    def scene_at(self, state: tuple[int, ...], jitter: np.ndarray) -> SceneSpec:
        spec = self.spec
        floor_y = spec.arena.floor_y_m
        objects, stack = [], {}
        for k, (o, place) in enumerate(zip(spec.objects, state[1:], strict=True)):
            if place >= self.n_loc:
                b = spec.bins[place - self.n_loc]
                level = stack.get(b.name, 0.0)
                stack[b.name] = level + o.bound_radius_m * 2 + 0.005
                x, y = b.x_m, floor_y - b.depth_m + o.bound_radius_m + level + 0.001
            else:
                x, y = float(self.loc[place] + jitter[k]), floor_y + o.radius_m + 0.0005
            objects.append(replace(o, x_m=x, y_m=y, angle_rad=0.0))
        cart_x = self._clear_cart_x(float(self.cart[state[0]] + jitter[-1]), objects)
        return replace(spec, objects=tuple(objects), pusher=replace(spec.pusher, x_m=cart_x))

    def cart_x_m(self, state: tuple[int, ...]) -> float:
        """Where `scene_at` places the cart for `state` (unperturbed)."""
        return self.scene_at(state, np.zeros(len(state))).pusher.x_m

    def _clear_cart_x(self, x_m: float, objects) -> float:
        """The cart position nearest x_m whose footprint touches no floor item, keeping every
        floor item on the side of the cart it has from x_m: the cart cannot pass items, so a
        placement beyond one would be a state its body cannot reach. Where no such place is
        free, the nearest free place on the 1 cm grid around x_m."""
        p, a = self.spec.pusher, self.spec.arena
        lo, hi = a.inner_left_m + p.width_m / 2, a.inner_right_m - p.width_m / 2
        floor = [(o.x_m, p.width_m / 2 + o.bound_radius_m + 0.005)
                 for o in objects if o.y_m > a.floor_y_m]
        lower = max([lo] + [x + gap + 1e-6 for x, gap in floor if x < x_m])
        upper = min([hi] + [x - gap - 1e-6 for x, gap in floor if x >= x_m])
        if lower <= upper:
            return float(min(max(x_m, lower), upper))
        for dx in np.arange(0.0, a.width_m, 0.01):
            for x in (x_m - dx, x_m + dx):
                if lo <= x <= hi and all(abs(ox - x) > gap for ox, gap in floor):
                    return float(x)
        return float(x_m)

    def run(self, state: tuple[int, ...], action: int, jitter: np.ndarray) -> tuple[int, ...]:
        self.runs += 1
        physics = Physics(self.scene_at(state, jitter), "pusher", truth=False)
        try:
            script = primitive(physics, action, self.cart, self.spacing_m)
            rate = physics.spec.physics.frame_rate_hz
            for _ in zip(range(int(ACTION_TIMEOUT_S * rate)), script, strict=False):
                physics.step_frame()
        except ControlError:
            return state
        for _ in range(int(SETTLE_S * physics.spec.physics.frame_rate_hz)):
            if settled(physics):
                break
            physics.step_frame()
        return self.snap(physics)

    def snap(self, physics: Physics) -> tuple[int, ...]:
        return self.read(physics.xy_m, physics.bin_index(physics.xy_m),
                         physics.pusher_body.position.x)

    def read(self, xy_m: np.ndarray, bins: np.ndarray, cart_x_m: float) -> tuple[int, ...]:
        """The discrete state of items at `xy_m` (bin index per item, -1 on the floor) and the
        cart at `cart_x_m`."""
        places = [self.n_loc + int(b) if b >= 0 else -1 for b in bins]
        free = set(np.flatnonzero(self.item_ok).tolist())
        on_floor = np.flatnonzero(np.asarray(bins) < 0)
        xs = xy_m[:, 0]
        # Nearest free location first for the item closest to a location: two items never share.
        pairs = sorted((abs(self.loc[j] - xs[k]), int(k), j) for k in on_floor for j in free)
        for _, k, j in pairs:
            if places[k] >= 0 or j not in free:
                continue
            places[k] = j
            free.discard(j)
        cart = int(np.argmin(np.abs(self.cart - cart_x_m)))
        return (cart, *places)


def settled(physics: Physics) -> bool:
    """Every item slower than `SETTLE_SPEED_MPS`: the moment an action's outcome is read."""
    return bool(np.abs(physics.v_mps).max() < SETTLE_SPEED_MPS)


def primitive(
    physics: Physics, action: int, cart_x_m: np.ndarray, spacing_m: float
) -> Iterator[None]:
    """The controller behind action index `action` (see `action_names`); `cart_x_m` holds the
    cart's place for each location."""
    n = len(cart_x_m)
    if action < n:
        return pusher_to(physics, float(cart_x_m[action]))
    direction = -1 if (action - n) % 2 == 0 else 1
    distance = spacing_m * (1 if action - n < 2 else 2)
    target = nearest_item(physics, direction)
    if target is None:
        raise ControlError(f"no item on the cart's {'left' if direction < 0 else 'right'}")
    return pusher_push(physics, target, direction, distance)


def nearest_item(physics: Physics, direction: int) -> int | None:
    """The closest item on the floor on the given side of the cart, or None."""
    cart_x = physics.pusher_body.position.x
    on_floor = physics.bin_index(physics.xy_m) < 0
    ahead = (physics.xy_m[:, 0] - cart_x) * direction > 0
    candidates = np.flatnonzero(on_floor & ahead)
    if len(candidates) == 0:
        return None
    return int(candidates[np.argmin(np.abs(physics.xy_m[candidates, 0] - cart_x))])


def reuse_key(sim: Simulator, state: tuple[int, ...], action: int, cart_x_m: float) -> tuple:
    """What an outcome can depend on: the cart's location and where `scene_at` puts it (items
    behind the cart can shift that place), the action, and the items that can take part.

    An item can take part if it is on the floor and either near the placed cart or ahead of
    it; for a drive, items ahead count only if at least one lies before the target (else the
    cart stops short of them all), and items behind do not count (the cart drives away from
    them; a push may first back up to its contact point, so near items behind count there)."""
    n = sim.n_loc
    if action < n:
        direction = np.sign(sim.cart[action] - cart_x_m)
        reach = abs(sim.cart[action] - cart_x_m) + NEAR_M
    else:
        direction = -1 if (action - n) % 2 == 0 else 1
        reach = np.inf
    near, ahead, in_reach = [], [], False
    for k, place in enumerate(state[1:]):
        if place >= n:
            continue
        dx = sim.loc[place] - cart_x_m
        if action < n and dx * direction < 0:
            continue
        if abs(dx) < NEAR_M:
            near.append((k, place))
        elif dx * direction > 0:
            ahead.append((k, place))
            in_reach |= abs(dx) < reach
    items = near + ahead if in_reach or action >= n else near
    return (state[0], cart_x_m, action, tuple(sorted(items)))


def _apply(state: tuple[int, ...], outcome: tuple) -> tuple[int, ...]:
    """Carry a cached outcome (cart, {item: place}) over to another state with the same key."""
    cart, moved = outcome
    new = list(state)
    new[0] = cart
    for k, place in moved:
        new[1 + k] = place
    return tuple(new)


@dataclass(frozen=True)
class SimulationJob:
    """(state, action) pairs to simulate in one scene, each once per row of its jitters
    (item offsets then the cart's, in metres); the unit of work sent to an engine's workers."""

    spec: SceneSpec
    locations_x_m: np.ndarray
    pairs: tuple[tuple[tuple[int, ...], int, np.ndarray], ...]


def simulate_job(job: SimulationJob) -> list[list[tuple[int, ...]]]:
    """For each pair, the state each jittered trial ends in: a pure function of the job."""
    sim = Simulator(job.spec, job.locations_x_m)
    return [[sim.run(state, a, j) for j in jitters] for state, a, jitters in job.pairs]


def _simulate(
    engine: Engine, spec: SceneSpec, locations: np.ndarray, pairs: list
) -> list[list[tuple[int, ...]]]:
    jobs = [SimulationJob(spec, locations, tuple(c)) for c in chunks(pairs, engine.workers, 8)]
    return [r for rs in engine.map(simulate_job, jobs) for r in rs]


def _jitters(entropy: int, key: tuple, config: InternalModelConfig, n_obj: int) -> np.ndarray:
    """The trials' offsets for a key: the first unperturbed, the others drawn from a generator
    seeded by the key itself, so they do not depend on which worker or in what order."""
    out = np.zeros((config.trials, n_obj + 1))
    if config.trials > 1:
        cart, x_m, action, items = key
        words = [cart, round(x_m * 1e6), action, *(v for item in items for v in item)]
        rng = np.random.default_rng([entropy, *words])
        out[1:] = rng.normal(0.0, config.perturbation_m, size=(config.trials - 1, n_obj + 1))
    return out


def max_locations(spec: SceneSpec) -> int:
    """The most floor locations whose neighbours are far enough apart for this layout's two
    largest items to lie side by side (canonical placements must not overlap)."""
    radii = sorted((o.bound_radius_m for o in spec.objects), reverse=True)
    locations = floor_locations(spec, 2)
    span_m = float(locations[1] - locations[0])
    if len(radii) < 2:
        return MAX_LOCATIONS
    need_m = radii[0] + radii[1] + 0.001
    return int(min(MAX_LOCATIONS, np.floor(span_m / need_m) + 1))


def check_locations(spec: SceneSpec, n_locations: int) -> None:
    """Refuse a grid so dense that items on neighbouring locations would overlap."""
    fits = max_locations(spec)
    if n_locations > fits:
        spacing_m = float(np.diff(floor_locations(spec, n_locations))[0])
        radii = sorted((o.bound_radius_m for o in spec.objects), reverse=True)
        raise ImitateError(
            f"n_locations={n_locations} (--locations) puts neighbouring locations "
            f"{spacing_m:.3f} m apart, but this layout's two largest items need "
            f"{radii[0] + radii[1]:.3f} m side by side; use at most {fits} locations in this "
            f"{spec.arena.width_m:g} m arena"
        )


def build_internal_model(
    spec: SceneSpec,
    config: InternalModelConfig,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None = None,
    engine: Engine | None = None,
) -> InternalModel:
    """Explore breadth-first from the scene's own start state, in the physics, one level at a
    time: a level's new (state, action) keys are simulated on the engine's workers (the one in
    force by default), then its rows are filled in order, so the model is the same whatever
    the engine and the number of workers."""
    config.validate()
    spec = spec.validate()
    check_locations(spec, config.n_locations)
    engine = engine or current_engine()
    entropy = int(rng.integers(2**63))
    locations = floor_locations(spec, config.n_locations)
    sim = Simulator(spec, locations)
    n_obj = len(spec.objects)
    actions = action_names(config.n_locations)
    start = sim.snap(Physics(spec, "pusher"))
    index: dict[tuple[int, ...], int] = {start: 0}
    order = [start]
    cache: dict[tuple, tuple[tuple, float]] = {}
    rows: list[list[tuple[int, float]]] = []
    runs = 0
    frontier = [start]
    while frontier:
        keys = []
        todo: dict[tuple, tuple[tuple[int, ...], int]] = {}
        for state in frontier:
            cart_x = sim.cart_x_m(state)
            keys.append([reuse_key(sim, state, a, cart_x) for a in range(len(actions))])
            for a, key in enumerate(keys[-1]):
                if key not in cache and key not in todo:
                    todo[key] = (state, a)
        pairs = [(s, a, _jitters(entropy, k, config, n_obj)) for k, (s, a) in todo.items()]
        for key, results in zip(todo, _simulate(engine, spec, locations, pairs), strict=True):
            counts: dict[tuple, int] = {}
            for result in results:
                outcome = (result[0], tuple((k, result[1 + k]) for k, _ in key[3]))
                counts[outcome] = counts.get(outcome, 0) + 1
            best = max(counts.items(), key=lambda kv: (kv[1], kv[0]))
            cache[key] = (best[0], best[1] / config.trials)
        runs += len(todo) * config.trials
        nexts = [[(_apply(s, cache[k][0]), cache[k][1]) for k in ks]
                 for s, ks in zip(frontier, keys, strict=True)]
        # A reused outcome that lands an item where one that took no part lies is the exception
        # to the reuse rule: that state is simulated as it is.
        clashes = [(i, a) for i, row in enumerate(nexts) for a, (nxt, _) in enumerate(row)
                   if _clash(nxt, sim.n_loc)]
        direct = _simulate(engine, spec, locations,
                           [(frontier[i], a, np.zeros((1, n_obj + 1))) for i, a in clashes])
        runs += len(clashes)
        for (i, a), results in zip(clashes, direct, strict=True):
            nexts[i][a] = (results[0], 1.0)
        frontier = []
        for row in nexts:
            out = []
            for nxt, p in row:
                if nxt not in index:
                    if len(order) >= config.max_states:
                        raise ImitateError(
                            f"the internal model exceeds max_states={config.max_states}; raise "
                            "it or use fewer locations or items"
                        )
                    index[nxt] = len(order)
                    order.append(nxt)
                    frontier.append(nxt)
                out.append((index[nxt], p))
            rows.append(out)
        if progress is not None:
            progress(len(rows), len(order))
    return InternalModel(
        locations_x_m=locations,
        cart_x_m=sim.cart,
        bin_x_m=np.array([b.x_m for b in spec.bins]),
        object_names=tuple(o.name for o in spec.objects),
        action_names=actions,
        states=np.array(order, dtype=np.int16),
        successors=np.array([[s for s, _ in r] for r in rows], dtype=np.int32),
        probabilities=np.array([[p for _, p in r] for r in rows], dtype=np.float32),
        start=0,
        simulations=runs,
    )


def _clash(state: tuple[int, ...], n_locations: int) -> bool:
    floor = [q for q in state[1:] if q < n_locations]
    return len(set(floor)) < len(floor)


@dataclass(frozen=True)
class Verification:
    """Sampled (state, action) pairs of a model re-simulated directly from the state itself;
    each mismatch is (state, action name, stored next state, simulated next state)."""

    pairs: int
    mismatches: tuple[tuple[tuple[int, ...], str, tuple[int, ...], tuple[int, ...]], ...]


def verify_model(
    spec: SceneSpec,
    config: InternalModelConfig,
    model: InternalModel,
    n_pairs: int,
    rng: np.random.Generator,
    engine: Engine | None = None,
) -> Verification:
    """Re-simulate `n_pairs` random (state, action) pairs (all of them if there are fewer)
    without reuse and compare with the stored successors: reuse must give what direct
    simulation gives."""
    if config.trials != 1:
        raise ImitateError(
            f"verification compares with one unperturbed simulation, which is the stored "
            f"outcome only for trials=1 (got trials={config.trials})"
        )
    if n_pairs < 0:
        raise ImitateError(f"n_pairs={n_pairs} must be >= 0")
    engine = engine or current_engine()
    n_states, n_actions = model.successors.shape
    flat = rng.choice(n_states * n_actions, size=min(n_pairs, n_states * n_actions),
                      replace=False)
    states = [tuple(model.states[f // n_actions].tolist()) for f in flat]
    actions = [int(f % n_actions) for f in flat]
    zero = np.zeros((1, len(spec.objects) + 1))
    results = _simulate(engine, spec.validate(), model.locations_x_m,
                        [(s, a, zero) for s, a in zip(states, actions, strict=True)])
    mismatches = []
    for s, a, r in zip(states, actions, results, strict=True):
        stored = tuple(model.states[model.successors[model.index[s], a]].tolist())
        if stored != r[0]:
            mismatches.append((s, model.action_names[a], stored, r[0]))
    return Verification(len(flat), tuple(mismatches))


def model_cache_key(spec: SceneSpec, config: InternalModelConfig) -> str:
    """What a cached model was built from: exploration version, scene, config and file format."""
    text = json.dumps(
        {"version": MODEL_VERSION, "cache_format": CACHE_FORMAT, "scene": spec.to_dict(),
         "config": asdict(config)},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


CACHE_FIELDS = ("key", "locations_x_m", "cart_x_m", "bin_x_m", "object_names", "action_names",
                "states", "successors", "probabilities", "start", "simulations")


def _model_arrays(model: InternalModel, key: str) -> dict[str, np.ndarray]:
    return {
        "key": np.array(key),
        "locations_x_m": model.locations_x_m,
        "cart_x_m": model.cart_x_m,
        "bin_x_m": model.bin_x_m,
        "object_names": np.array(model.object_names),
        "action_names": np.array(model.action_names),
        "states": model.states,
        "successors": model.successors,
        "probabilities": model.probabilities,
        "start": np.array(model.start),
        "simulations": np.array(model.simulations),
    }


def _model_from_arrays(data: dict[str, np.ndarray], key: str, spec: SceneSpec,
                       config: InternalModelConfig) -> InternalModel:
    """The model a cache file holds, checked against the key and the scene it must be for;
    raises `CorruptFile` (the reason, without the path) if it is not that model."""
    missing = [name for name in CACHE_FIELDS if name not in data]
    if missing:
        raise CorruptFile(f"it lacks {', '.join(missing)}")
    if str(data["key"]) != key:
        raise CorruptFile(f"it holds the model of key {str(data['key'])!r}, not {key!r}")
    states, successors, probabilities = data["states"], data["successors"], data["probabilities"]
    names = tuple(str(x) for x in data["object_names"])
    actions = tuple(str(x) for x in data["action_names"])
    n_states = states.shape[0] if states.ndim == 2 else -1
    if (names != tuple(o.name for o in spec.objects)
            or actions != action_names(config.n_locations)
            or states.shape != (n_states, 1 + len(names))
            or successors.shape != (n_states, len(actions))
            or probabilities.shape != successors.shape
            or data["locations_x_m"].shape != (config.n_locations,)
            or data["cart_x_m"].shape != (config.n_locations,)
            or data["bin_x_m"].shape != (len(spec.bins),)
            or not 0 <= int(data["start"]) < max(n_states, 0)
            or (successors.size and not 0 <= successors.min() <= successors.max() < n_states)):
        raise CorruptFile("its arrays do not fit this scene and config (wrong shapes or names)")
    return InternalModel(
        locations_x_m=data["locations_x_m"],
        cart_x_m=data["cart_x_m"],
        bin_x_m=data["bin_x_m"],
        object_names=names,
        action_names=actions,
        states=states,
        successors=successors,
        probabilities=probabilities,
        start=int(data["start"]),
        simulations=int(data["simulations"]),
    )


def _load_cached(path: Path, key: str, spec: SceneSpec,
                 config: InternalModelConfig) -> InternalModel | None:
    """The cached model at `path`, or None (with one warning line) if it is not usable."""
    try:
        return _model_from_arrays(read_npz_checked(path), key, spec, config)
    except CorruptFile as exc:
        why = str(exc).split(" is damaged: ", 1)[-1]
        log.warning("internal-model cache %s is damaged (%s); rebuilding it", path, why)
    except OSError as exc:
        log.warning("internal-model cache %s cannot be read (%s); rebuilding it", path,
                    exc.strerror or exc)
    return None


def cached_internal_model(
    spec: SceneSpec,
    config: InternalModelConfig,
    rng: np.random.Generator,
    cache_dir: Path,
    progress: Callable[[int, int], None] | None = None,
) -> InternalModel:
    """Load the model for this scene and config from `cache_dir`, or build and store it.

    A cache file that does not load, does not match its checksum or holds another key's model
    is reported in one warning line and rebuilt; a cache that cannot be used at all (a
    directory where the file goes, a directory that cannot be written) is reported and the
    model built in memory only."""
    key = model_cache_key(spec, config)
    path = Path(cache_dir) / f"internal-{key}.npz"
    if path.is_dir():
        log.warning("internal-model cache %s is a directory, not a file; building the model in "
                    "memory (remove that directory to cache it again)", path)
        return build_internal_model(spec, config, rng, progress)
    if path.exists():
        model = _load_cached(path, key, spec, config)
        if model is not None:
            return model
    model = build_internal_model(spec, config, rng, progress)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_npz_atomic(path, _model_arrays(model, key))
    except OSError as exc:
        log.warning("internal-model cache directory %s cannot be used (%s); the model was built "
                    "in memory only", path.parent, exc.strerror or exc)
    except EnvironmentFailure as exc:
        log.warning("internal-model cache not written (%s); the model was built in memory only",
                    exc)
    return model
