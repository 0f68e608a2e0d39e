"""The agents of one DOM in a run: built-ins made fresh, learned ones trained (or loaded) on
their training episodes, and the run's training entries (what was trained, on which seeds,
whether it was new)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from real2sim.evaluate import rules as protocol_rules
from real2sim.evaluate.agents import LEARNED_AGENTS, Agent, make_agent
from real2sim.evaluate.task import DomView

RUN_FACTS: tuple[str, ...] = ("seconds", "reused", "origin", "policy_path", "notes")
"""Training entries' fields that describe this run (how long, trained now or loaded, where,
why a stored policy was not used), not its results."""


@dataclass
class AgentMaker:
    """Makes every DOM's agents for one run and keeps its training entries.

    ``origin`` of an entry: ``trained`` (a new policy file), ``stored`` (one that existed
    before this run) or ``this run`` (trained earlier in this run for a DOM of the same
    content), so the summary's counts are true."""

    config: Any
    """The run's EvaluationConfig: agents, seed, train_steps, threads, n_envs, sample_policies
    and policy_dir are read from it."""
    rules: protocol_rules.Rules
    log: Callable[[str], None] | None = None
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None
    entries: list[dict[str, Any]] = field(default_factory=list)
    _trained: set[str] = field(default_factory=set)

    def make(
        self, view: DomView, document: Mapping[str, Any], scenario: str, graph: int, label: str
    ) -> list[Agent]:
        """The agents for the DOM ``view`` (of ``document``) of ``scenario``."""
        made: list[Agent] = []
        learning: tuple[DomView, dict[str, Any]] | None = None
        for spec in self.config.agents:
            if not isinstance(spec, str):
                made.append(spec)
                continue
            name = spec.strip().lower()
            if name not in LEARNED_AGENTS:
                made.append(make_agent(name, seed=self.config.seed))
                continue
            if learning is None:
                learning = self._training_view(view, document, scenario)
            made.append(self._learned(name, learning, scenario, graph, label))
        return made

    def training_config(self, name: str) -> Any:
        """The :class:`~real2sim.evaluate.env.TrainingConfig` of learned agent ``name`` in this
        run (its policy key follows from it and the training view)."""
        from real2sim.evaluate import env

        config = self.config
        return env.TrainingConfig(
            agent=name,
            steps=config.train_steps,
            seed=config.seed,
            no_stay=self.rules.no_stay,
            threads=config.threads,
            n_envs=config.n_envs,
        )

    def training_view(self, view: DomView, document: Mapping[str, Any], scenario: str) -> DomView:
        """The DOM learned agents train on for the DOM ``view`` (of ``document``)."""
        return self._training_view(view, document, scenario)[0]

    def _training_view(
        self, view: DomView, document: Mapping[str, Any], scenario: str
    ) -> tuple[DomView, dict[str, Any]]:
        """The DOM learned agents train on, and the seeds of both (for the entries)."""
        tested = protocol_rules.episode_seeds(document)
        derived = protocol_rules.training_dom(document, scenario, self.rules)
        if derived is None:
            return view, {"train_episodes": 0, "train_seeds": sorted(set(tested))}
        seeds = protocol_rules.episode_seeds(derived)
        return DomView(derived, f"{scenario} training DOM"), {
            "train_episodes": len(derived["episodes"]),
            "train_seeds": sorted(set(seeds)),
        }

    def _learned(
        self,
        name: str,
        learning: tuple[DomView, dict[str, Any]],
        scenario: str,
        graph: int,
        label: str,
    ) -> Agent:
        from real2sim.evaluate import env

        training_view, seeds = learning
        description = f"{name} on the {scenario} DOM of {label}"
        if self.log is not None:
            self.log(f"policy for {description}")
        progress, config = self.training_progress, self.config
        policy = env.train_policy(
            training_view,
            self.training_config(name),
            directory=config.policy_dir,
            progress=progress(f"training {description}") if progress else None,
        )
        origin = "trained"
        if policy.reused:
            origin = "this run" if policy.key in self._trained else "stored"
        self._trained.add(policy.key)
        self.entries.append(
            {
                "graph": graph,
                "scenario": scenario,
                "agent": name,
                "steps": policy.steps,
                "key": policy.key,
                "policy": policy.path.name if policy.path is not None else None,
                **seeds,
                # Run facts, not results: for_storage() leaves them out of the document.
                "seconds": round(policy.seconds, 3),
                "reused": policy.reused,
                "origin": origin,
                "policy_path": str(policy.path) if policy.path is not None else None,
                "notes": list(policy.notes),
            }
        )
        deterministic = not config.sample_policies
        return env.PolicyAgent(policy, deterministic, config.threads, config.seed)
