"""Matching on one demonstration, as a reference recording holds it: computed, logged, read back.

Matching is the correspondence stage on one scene: the pusher's internal model of it, the
distance network D learned briefly with a fixed seed, the A* state mapping of the observed
demonstration onto the internal model under that D, and the policy it gives, executed in the
physics with its reward. Everything is logged exactly (arrays as tensors, D's weights float32),
so a test can replay the mapping from the recorded model and weights. Paths, all static:

- `correspond/config`: TextDocument, JSON of the model and learn configs, the seed and the
  learning iterations run.
- `correspond/internal_model/0`: GraphNodes + GraphEdges for the viewer (`correspond.log`).
- `correspond/internal_model/0/<array>`: Tensor per `InternalModel` array (`MODEL_ARRAYS`).
- `correspond/internal_model/0/names`: TextDocument, JSON of start, object and action names and
  the number of simulations exploration ran.
- `correspond/distance/<parameter>`: Tensor (float32) per parameter of D's state dict.
- `correspond/policy/0`: TextDocument, JSON of the state mapping path [[s, j], ...], the actions
  between its nodes (-1 = stay), the robot's actions (ints and names), path cost and reward.
- `correspond/policy/0/mapping`: the same mapping as a markdown table, for reading.
The learning curve and per-iteration search trees use `correspond.log.log_iteration`
(`correspond/reward/...`, `correspond/search/0`, `correspond/mapping/0` on `iteration`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
import torch

from correspond.config import InternalModelConfig, LearnConfig
from correspond.distance import DistanceNet
from correspond.execute import execute_policy
from correspond.internal_model import InternalModel
from correspond.learn import Demonstration, IterationRecord, learn
from correspond.log import (
    CONFIG_PATH,
    INTERNAL_MODEL_PATH,
    REWARD_PATH,
    SEARCH_PATH,
    log_internal_model,
    log_iteration,
    log_reward_series,
    mapping_markdown,
)
from correspond.run import explored_model, pusher_can_solve
from correspond.search import SearchResult, astar
from observe.io import column, first_values, open_stream
from observe.model import DemonstrationModel
from world.errors import ImitateError
from world.spec import SceneSpec

MODEL_PATH = f"{INTERNAL_MODEL_PATH}/0"
NAMES_PATH = f"{MODEL_PATH}/names"
DISTANCE_PATH = "correspond/distance"
POLICY_PATH = "correspond/policy/0"
MAPPING_PATH = f"{POLICY_PATH}/mapping"
MODEL_ARRAYS = {  # InternalModel field -> dtype it is stored and read back as
    "states": np.int16,
    "successors": np.int32,
    "probabilities": np.float32,
    "locations_x_m": np.float64,
    "cart_x_m": np.float64,
    "bin_x_m": np.float64,
}


@dataclass(frozen=True)
class Match:
    """What matching made of one demonstration."""

    seed: int
    model_config: InternalModelConfig
    learn_config: LearnConfig
    model: InternalModel
    weights: dict[str, np.ndarray] = field(repr=False)  # D's state dict, float32
    history: tuple[IterationRecord, ...] = field(repr=False)
    mapping: SearchResult = field(repr=False)
    reward: float

    @property
    def robot_action_names(self) -> tuple[str, ...]:
        return tuple(self.model.action_names[a] for a in self.mapping.robot_actions)


@dataclass(frozen=True)
class RecordedMatch:
    """Matching's outputs as a recording holds them."""

    path: Path
    config: dict
    model: InternalModel
    weights: dict[str, np.ndarray]
    mapping_path: tuple[tuple[int, int], ...]
    actions: tuple[int, ...]
    robot_actions: tuple[int, ...]
    robot_action_names: tuple[str, ...]
    cost: float
    reward: float


def state_mapping(net: DistanceNet, demo: Demonstration) -> SearchResult:
    """A* over (internal state, observed index) with D's full cost matrix (no noise)."""
    return astar(demo.model.successors, net.matrix(demo.features), demo.model.start)


def distance_from_weights(weights: dict[str, np.ndarray], hidden: int) -> DistanceNet:
    """A distance network holding exactly the given float32 weights."""
    n_inputs = int(weights["hidden.weight"].shape[1])
    net = DistanceNet(n_inputs, torch.Generator().manual_seed(0), hidden)
    net.load_state_dict({k: torch.from_numpy(np.array(v, np.float32)) for k, v in weights.items()})
    return net


def match_demonstration(
    spec: SceneSpec,
    seed: int,
    observed: DemonstrationModel,
    model_config: InternalModelConfig,
    learn_config: LearnConfig,
    cache_dir: Path,
    rng: np.random.Generator,
    torch_generator: torch.Generator,
    on_explore: Callable[[int, int], None] | None = None,
    on_iteration: Callable[[IterationRecord], None] | None = None,
) -> Match:
    """Internal model of the layout of `seed` (cached), D learned (its exploration noise from
    `rng`, its initial weights from `torch_generator`), the state mapping and its policy's
    reward in the physics. Raises `ImitateError` if the pusher's own model of the scene holds
    no goal state (a layout for the hand only)."""
    model = explored_model(spec, seed, model_config.validate(), cache_dir, on_explore)
    if not pusher_can_solve(spec, model):
        raise ImitateError(
            f"the pusher's own model of this {spec.task} layout (seed {seed}) holds no state with "
            "every item at its goal, so matching cannot succeed; generate the layout with "
            "--for-pusher or try another --seed"
        )
    demo = Demonstration.build(spec, model, observed)
    learner, history = learn([demo], learn_config.validate(), rng, torch_generator,
                             on_iteration)
    mapping = state_mapping(learner.net, demo)
    _, reward = execute_policy(spec, model, mapping.robot_actions, seed)
    weights = {k: v.detach().numpy().astype(np.float32) for k, v in
               learner.net.state_dict().items()}
    return Match(seed, model_config, learn_config, model, weights, tuple(history), mapping,
                 reward + 0.0)  # + 0.0 turns a -0.0 reward into 0.0


def log_match(rec: rr.RecordingStream, match: Match) -> None:
    """Every output of `match` at the paths in this module's docstring."""
    model = match.model
    config = {"seed": match.seed, "model": asdict(match.model_config),
              "learn": asdict(match.learn_config), "iterations_run": len(match.history)}
    rec.log(CONFIG_PATH, rr.TextDocument(json.dumps(config, indent=2, sort_keys=True)),
            static=True)
    log_internal_model(rec, 0, model)
    for name, dtype in MODEL_ARRAYS.items():
        rec.log(f"{MODEL_PATH}/{name}", rr.Tensor(getattr(model, name).astype(dtype)),
                static=True)
    names = {"start": model.start, "object_names": list(model.object_names),
             "action_names": list(model.action_names), "simulations": model.simulations}
    rec.log(NAMES_PATH, rr.TextDocument(json.dumps(names, indent=2)), static=True)
    for name, values in match.weights.items():
        rec.log(f"{DISTANCE_PATH}/{name}", rr.Tensor(values), static=True)
    m = match.mapping
    policy = {"path": [list(n) for n in m.path], "actions": list(m.actions),
              "robot_actions": list(m.robot_actions),
              "robot_action_names": list(match.robot_action_names),
              # float32 D values summed: CPUs with other matmul kernels differ past the 7th
              # digit, so the recording keeps six decimals and stays equal across machines
              "cost": round(m.cost, 6), "reward": match.reward}
    rec.log(POLICY_PATH, rr.TextDocument(json.dumps(policy, indent=2)), static=True)
    rec.log(MAPPING_PATH, rr.TextDocument(mapping_markdown(model, m), media_type="text/markdown"),
            static=True)
    log_reward_series(rec)
    for record in match.history:
        log_iteration(rec, record, (model,))
    rec.reset_time()


def match_layout() -> rrb.Container:
    """The matching outputs side by side: the learning curve and the state mapping table, the
    internal model and the search tree of the last iteration, the policy."""
    return rrb.Horizontal(
        rrb.Vertical(
            rrb.TimeSeriesView(name="reward", origin=f"/{REWARD_PATH}"),
            rrb.TextDocumentView(name="state mapping", origin=f"/{MAPPING_PATH}"),
        ),
        rrb.Vertical(
            rrb.GraphView(name="internal model", origin=f"/{MODEL_PATH}"),
            rrb.GraphView(name="search tree", origin=f"/{SEARCH_PATH}/0"),
            rrb.TextDocumentView(name="policy", origin=f"/{POLICY_PATH}"),
        ),
        name="matching",
    )


def match_report(match: Match) -> dict:
    """The `match` keys of `imitate demo --match --report`."""
    return {
        "internal_states": match.model.n_states,
        "iterations_run": len(match.history),
        "rewards": [round(r.current_reward, 6) for r in match.history],
        "mapping_nodes": len(match.mapping.path),
        "actions": list(match.robot_action_names),
        "reward": round(match.reward, 6),
        "success": match.reward == 0.0,
    }


def _fail(path: Path, why: str) -> ImitateError:
    return ImitateError(f"cannot read matching from {str(path)!r}: {why}; record it with "
                        "`imitate demo --for-pusher --match`")


def _tensor(batch: pa.RecordBatch) -> np.ndarray | None:
    col = column(batch, "Tensor:data")
    if col is None:
        return None
    data = first_values(col)[0]
    return np.array(data["buffer"]).reshape([int(n) for n in data["shape"]])


def _text(batch: pa.RecordBatch) -> str | None:
    col = column(batch, "TextDocument:text")
    return None if col is None else first_values(col)[0]


def read_match(path: str | Path) -> RecordedMatch:
    """The internal model, D's weights, the state mapping and the policy of a recording."""
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "there is no such file")
    tensors: dict[str, np.ndarray] = {}
    texts: dict[str, str] = {}
    chunks = open_stream(path).filter(content=["/correspond/**"]).to_chunks()
    for chunk in chunks:
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        if (values := _tensor(batch)) is not None:
            tensors[entity] = values
        if (text := _text(batch)) is not None:
            texts[entity] = text
    missing = [p for p in (CONFIG_PATH, NAMES_PATH, POLICY_PATH) if p not in texts]
    missing += [f"{MODEL_PATH}/{n}" for n in MODEL_ARRAYS if f"{MODEL_PATH}/{n}" not in tensors]
    if missing:
        raise _fail(path, f"it lacks {', '.join(missing)}")
    names = json.loads(texts[NAMES_PATH])
    arrays = {n: tensors[f"{MODEL_PATH}/{n}"].astype(dtype) for n, dtype in MODEL_ARRAYS.items()}
    model = InternalModel(
        object_names=tuple(names["object_names"]),
        action_names=tuple(names["action_names"]),
        start=int(names["start"]),
        simulations=int(names["simulations"]),
        **arrays,
    )
    prefix = DISTANCE_PATH + "/"
    weights = {e[len(prefix):]: v.astype(np.float32) for e, v in sorted(tensors.items())
               if e.startswith(prefix)}
    if not weights:
        raise _fail(path, f"it has no {DISTANCE_PATH}/<parameter> tensors")
    policy = json.loads(texts[POLICY_PATH])
    return RecordedMatch(
        path=path,
        config=json.loads(texts[CONFIG_PATH]),
        model=model,
        weights=weights,
        mapping_path=tuple((int(s), int(j)) for s, j in policy["path"]),
        actions=tuple(int(a) for a in policy["actions"]),
        robot_actions=tuple(int(a) for a in policy["robot_actions"]),
        robot_action_names=tuple(policy["robot_action_names"]),
        cost=float(policy["cost"]),
        reward=float(policy["reward"]),
    )
