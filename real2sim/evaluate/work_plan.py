"""The evaluation as a work plan: independent units (train one policy; score every agent on one
(graph, scenario) block) that can run anywhere, and the driver that assembles their results.

Each unit is a pure function of its arguments (the DOM documents, the config, the rules, the
start nodes and, for learned agents, the policy files' bytes), so the same results document
comes out whether the units ran in this process, on local processes or on a Ray cluster
(:mod:`~real2sim.evaluate.executors`). The driver alone writes: the policies into
``policy_dir`` as their units return, and each finished block into the
:class:`~real2sim.evaluate.block_store.BlockStore`, so an interrupted run resumes where it
stopped. A block is all agents on one DOM because the exact optimum and TA of each
(start, episode) are shared by the agents of that DOM.

Run in this process (``--workers 1``), training and scoring go through today's objects
directly (policies trained into ``policy_dir`` with their progress bars, episodes counted one
by one); on workers, a unit trains into a temporary folder and returns the files.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from real2sim import __version__, documents
from real2sim.evaluate import rules as protocol_rules
from real2sim.evaluate.agents import LEARNED_AGENTS
from real2sim.evaluate.block_store import BlockStore
from real2sim.evaluate.executors import Executor, InProcess, Unit
from real2sim.evaluate.perception import GraphPerception
from real2sim.evaluate.scoring import Scoring
from real2sim.evaluate.task import DomView, dom_content_sha256
from real2sim.evaluate.training import AgentMaker

NOT_IN_RESULTS: tuple[str, ...] = (
    "agents", "policy_dir", "agent_timeout", "workers", "executor", "ray_address",
    "perception_model",
)  # fmt: skip
"""EvaluationConfig fields a block's records do not depend on (agents count by name and
policy key, the detector by what it found; where the work runs never changes a result)."""

Files = dict[str, bytes]


@dataclass(frozen=True)
class Block:
    """One (graph, scenario) DOM of the run, as scored."""

    graph: int
    scenario: str
    label: str
    document: Mapping[str, Any]
    starts: tuple[str, ...]

    @property
    def source(self) -> str:
        return f"{self.label} {self.scenario} DOM"

    def view(self) -> DomView:
        return DomView(self.document, source=self.source)


def blocks_of(
    prepared: Sequence[Mapping[str, Mapping[str, Any]]],
    start_nodes: Sequence[Sequence[str]],
    labels: Sequence[str],
) -> list[Block]:
    """Every (graph, scenario) block, in the order the results list them."""
    return [
        Block(index, scenario, label, document, tuple(starts))
        for index, (group, starts, label) in enumerate(
            zip(prepared, start_nodes, labels, strict=True)
        )
        for scenario, document in group.items()
    ]


def block_key(
    config: Any,
    block: Block,
    policy_keys: Mapping[str, str],
    seen_as: str = "perfect",
    detector: GraphPerception | None = None,
) -> str:
    """What a block's records depend on (block_store's key): under ``seen_as`` perception,
    with what ``detector`` found at each node of the graph when it is not perfect."""
    settings = {
        f.name: _plain(getattr(config, f.name))
        for f in fields(config)
        if f.name not in NOT_IN_RESULTS
    }
    return documents.sha256_json(
        {
            "real2sim": __version__,
            "results": documents.CURRENT_VERSIONS["results"],
            "dom": dom_content_sha256(block.document),
            "graph": block.graph,
            "scenario": block.scenario,
            "label": block.label,
            "starts": list(block.starts),
            "agents": [_agent_name(agent) for agent in config.agents],
            "policies": dict(sorted(policy_keys.items())),
            "settings": settings,
            "seen_as": seen_as,
            "detected": sorted([*key, *value] for key, value in detector.views.items())
            if detector is not None and seen_as != "perfect"
            else None,
        }
    )


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(item) for item in value]
    if isinstance(value, Path):
        return str(value)
    return value


def _agent_name(agent: Any) -> str:
    return agent.strip().lower() if isinstance(agent, str) else str(agent.name)


def _learned(config: Any) -> list[str]:
    return [
        name for name in (_agent_name(agent) for agent in config.agents) if name in LEARNED_AGENTS
    ]


# --------------------------------------------------------------------------- the units


def train_unit(
    config: Any, rules: protocol_rules.Rules, block: Block, agent: str, stored: Files
) -> dict[str, Any]:
    """Train (or load from ``stored``) ``agent``'s policy for ``block``: its training entry and
    the policy's files."""
    with tempfile.TemporaryDirectory(prefix="real2sim-policy-") as folder:
        directory = Path(folder)
        _write_files(directory, stored)
        maker = AgentMaker(replace(config, agents=(agent,), policy_dir=directory), rules)
        maker.make(block.view(), block.document, block.scenario, block.graph, block.label)
        files = {path.name: path.read_bytes() for path in sorted(directory.iterdir())}
    return {"entry": maker.entries[0], "files": files}


def score_unit(
    config: Any,
    rules: protocol_rules.Rules,
    block: Block,
    policies: Files,
    detector: GraphPerception | None,
) -> dict[str, Any]:
    """Every agent of ``config`` on every (start, episode) of ``block``, as ``detector`` sees
    it (None: as it is): its records, timing and agent seconds. The agents are made on the
    true DOM (learned ones load their policies from ``policies``)."""
    with tempfile.TemporaryDirectory(prefix="real2sim-policy-") as folder:
        directory = Path(folder)
        _write_files(directory, policies)
        maker = AgentMaker(replace(config, policy_dir=directory), rules)
        view = block.view()
        agents = maker.make(view, block.document, block.scenario, block.graph, block.label)
        scored = view if detector is None else detector.see(view)
        scoring = new_scoring(config, rules, total=0, progress=None)
        scoring.scenario(block.graph, block.scenario, scored, list(block.starts), agents)
    return _block_result(scoring)


def new_scoring(
    config: Any,
    rules: protocol_rules.Rules,
    total: int,
    progress: Callable[[int, int], None] | None,
) -> Scoring:
    """The scoring of a run (or of one unit) by ``config``'s agents and rules."""
    return Scoring(
        [_agent_name(agent) for agent in config.agents],
        episodes=config.episodes,
        no_stay=rules.no_stay,
        ta=config.ta,
        ta_set=config.ta_set,
        keep_trajectories=config.keep_trajectories,
        total=total,
        progress=progress,
    )


def _block_result(scoring: Scoring) -> dict[str, Any]:
    return {
        "records": scoring.records,
        "timing": asdict(scoring.timing),
        "agent_seconds": dict(scoring.agent_seconds),
    }


def _write_files(directory: Path, files: Files) -> None:
    for name, data in files.items():
        (directory / name).write_bytes(data)


# --------------------------------------------------------------------------- the driver


@dataclass
class Driver:
    """Runs the plan of one evaluation and fills each perception's ``scorings`` and
    ``maker.entries`` in plan order, whichever executor ran the units."""

    config: Any
    rules: protocol_rules.Rules
    maker: AgentMaker
    scorings: Mapping[str, Scoring]
    """Per perception scored ("perfect", "detector"), the run's scoring."""
    executor: Executor
    detectors: Sequence[GraphPerception] = ()
    """Per graph, what the detector finds (needed when a perception is not perfect)."""
    store: BlockStore | None = None
    log: Callable[[str], None] | None = None
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None
    resumed: int = 0
    """Blocks taken from the store (finished by an earlier, interrupted run)."""

    def run(self, blocks: Sequence[Block]) -> None:
        if isinstance(self.executor, InProcess):
            self._in_process(blocks)
        else:
            policy_keys, policies = self._train(blocks)
            self._score(blocks, policy_keys, policies)
        if self.resumed and self.log is not None:
            units = len(blocks) * len(self.scorings)
            self.log(f"{self.resumed} of {units} blocks kept from an earlier run")

    def _detector(self, block: Block, seen_as: str) -> GraphPerception | None:
        return None if seen_as == "perfect" else self.detectors[block.graph]

    def _key(self, block: Block, keys: Mapping[str, str], seen_as: str) -> str:
        return block_key(self.config, block, keys, seen_as, self._detector(block, seen_as))

    # In this process: today's path, block by block, with the store in between.
    def _in_process(self, blocks: Sequence[Block]) -> None:
        for block in blocks:
            view = block.view()
            agents = self.maker.make(view, block.document, block.scenario, block.graph, block.label)
            keys = self._keys_of(block)
            for seen_as, scoring in self.scorings.items():
                key = self._key(block, keys, seen_as)
                kept = self.store.get(key) if self.store is not None else None
                if kept is not None:
                    self.resumed += 1
                    self._merge(scoring, kept)
                    continue
                detector = self._detector(block, seen_as)
                scored = view if detector is None else detector.see(view)
                before = len(scoring.records)
                timing, seconds = asdict(scoring.timing), dict(scoring.agent_seconds)
                scoring.scenario(block.graph, block.scenario, scored, list(block.starts), agents)
                if self.store is not None:
                    self.store.put(
                        key,
                        {
                            "records": scoring.records[before:],
                            "timing": _difference(asdict(scoring.timing), timing),
                            "agent_seconds": _difference(dict(scoring.agent_seconds), seconds),
                        },
                    )

    def _keys_of(self, block: Block) -> dict[str, str]:
        """The policy keys of ``block``'s learned agents (from the training entries)."""
        return {
            entry["agent"]: entry["key"]
            for entry in self.maker.entries
            if entry["graph"] == block.graph and entry["scenario"] == block.scenario
        }

    @staticmethod
    def _merge(scoring: Scoring, block: Mapping[str, Any], count: bool = True) -> None:
        """A finished block's results into ``scoring`` (``count``: on the bar now)."""
        scoring.records.extend(block["records"])
        for name, value in block["timing"].items():
            setattr(scoring.timing, name, getattr(scoring.timing, name) + value)
        for name, value in block["agent_seconds"].items():
            scoring.agent_seconds[name] += value
        scoring.done += len(block["records"])
        if count and scoring.progress is not None:
            scoring.progress(scoring.done, scoring.total)

    # On workers: every policy first (kept as its unit returns), then the blocks.
    def _train(self, blocks: Sequence[Block]) -> tuple[list[dict[str, str]], dict[str, Files]]:
        """Train each distinct policy once; the policy keys per block and every policy's files."""
        specs = [
            (index, agent, _policy_key(self.config, self.rules, block, agent))
            for index, block in enumerate(blocks)
            for agent in _learned(self.config)
        ]
        first: dict[str, int] = {}
        for position, (_, _, key) in enumerate(specs):
            first.setdefault(key, position)
        units = [
            Unit(
                train_unit,
                (self.config, self.rules, blocks[index], agent, self._stored_files(agent, key)),
                f"training {agent} on the {blocks[index].scenario} DOM of {blocks[index].label}",
            )
            for index, agent, key in (specs[position] for position in first.values())
        ]
        trained: dict[str, dict[str, Any]] = {}
        files: dict[str, Files] = {}

        def keep(position: int, result: dict[str, Any]) -> None:
            entry = result["entry"]
            trained[entry["key"]] = entry
            files[entry["key"]] = result["files"]
            self._write_policy(result["files"])

        if units:
            if self.log is not None:
                self.log(f"{len(units)} policies to train or load on {self.executor.name}")
            bar = self.training_progress("training policies") if self.training_progress else None
            self.executor.run(units, keep, bar)
        per_block: list[dict[str, str]] = [{} for _ in blocks]
        for position, (index, agent, key) in enumerate(specs):
            entry = trained[key]
            if first[key] != position:  # the same policy again: as AgentMaker reuses it
                entry = {**entry, "graph": blocks[index].graph, "scenario": blocks[index].scenario,
                         "reused": True, "origin": "this run"}  # fmt: skip
            self.maker.entries.append(_at_policy_dir(entry, self.config.policy_dir))
            per_block[index][agent] = key
        return per_block, files

    def _stored_files(self, agent: str, key: str) -> Files:
        """The files of ``agent``'s policy ``key`` already in policy_dir, if any."""
        directory = self.config.policy_dir
        if directory is None:
            return {}
        from real2sim.evaluate import policies

        wanted = policies.PolicyFiles.of(Path(directory), agent, key)
        return {
            path.name: path.read_bytes()
            for path in (wanted.params, wanted.weights)
            if path.is_file()
        }

    def _write_policy(self, files: Files) -> None:
        directory = self.config.policy_dir
        if directory is None:
            return
        from real2sim.imaging import write_bytes

        Path(directory).mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            target = Path(directory) / name
            if not target.is_file() or target.read_bytes() != data:
                write_bytes(target, data)

    def _score(
        self,
        blocks: Sequence[Block],
        policy_keys: Sequence[Mapping[str, str]],
        policies: Mapping[str, Files],
    ) -> None:
        plan = [(index, seen_as) for index in range(len(blocks)) for seen_as in self.scorings]
        results: dict[tuple[int, str], dict[str, Any]] = {}
        units, unit_plan, keys = [], [], {}
        for index, seen_as in plan:
            block = blocks[index]
            key = keys[index, seen_as] = self._key(block, policy_keys[index], seen_as)
            kept = self.store.get(key) if self.store is not None else None
            if kept is not None:
                self.resumed += 1
                results[index, seen_as] = kept
                continue
            block_files = {
                name: data
                for policy in policy_keys[index].values()
                for name, data in policies[policy].items()
            }
            units.append(
                Unit(
                    score_unit,
                    (self.config, self.rules, block, block_files, self._detector(block, seen_as)),
                    f"scoring the {block.scenario} DOM of {block.label}"
                    + ("" if seen_as == "perfect" else f" ({seen_as} perception)"),
                )
            )
            unit_plan.append((index, seen_as))
        counted = dict.fromkeys(self.scorings, 0)
        for (_, seen_as), block_result in results.items():
            counted[seen_as] += len(block_result["records"])

        def keep(position: int, result: dict[str, Any]) -> None:
            index, seen_as = unit_plan[position]
            results[index, seen_as] = result
            if self.store is not None:
                self.store.put(keys[index, seen_as], result)
            counted[seen_as] += len(result["records"])  # blocks finish whole on workers
            scoring = self.scorings[seen_as]
            if scoring.progress is not None:
                scoring.progress(counted[seen_as], scoring.total)

        if units:
            self.executor.run(units, keep)
        for index, seen_as in plan:
            self._merge(self.scorings[seen_as], results[index, seen_as], count=False)


def _at_policy_dir(entry: dict[str, Any], policy_dir: Any) -> dict[str, Any]:
    """The entry naming the policy where the driver keeps it (not the worker's temporary)."""
    path = entry.get("policy_path")
    if path is not None and policy_dir is not None:
        path = str(Path(policy_dir) / Path(path).name)
    return {**entry, "policy_path": path}


def _difference(after: Mapping[str, Any], before: Mapping[str, Any]) -> dict[str, Any]:
    return {name: value - before.get(name, 0) for name, value in after.items()}


def _policy_key(config: Any, rules: protocol_rules.Rules, block: Block, agent: str) -> str:
    """The key AgentMaker gives ``agent``'s policy for ``block`` (where its files are)."""
    from real2sim.evaluate import env

    maker = AgentMaker(replace(config, agents=(agent,)), rules)
    training_view = maker.training_view(block.view(), block.document, block.scenario)
    return env.policy_key(training_view, maker.training_config(agent))
