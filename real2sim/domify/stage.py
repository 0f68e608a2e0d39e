"""Domify as a pipeline stage: a revision's scene graph (and a habits file) -> a DOM in doms/."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim.domify.config import DomifyConfig
from real2sim.domify.generate import run
from real2sim.pipeline import Inputs, Output, Progress


@dataclass(frozen=True)
class DomifyStage:
    """A scene graph (and a habits file) -> the DOM in ``doms/`` (pipeline.Stage).

    Inputs: "graph" (a revision or a scene-graph/DOM file) and "habits" when given. Only
    documents: the runner writes the DOM and records it.
    """

    name: str = "domify"
    folder: str = "doms"
    up_to_date: str = "the DOM is up to date"

    def params(self, config: DomifyConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return dataclasses.asdict(config)

    def run(
        self, config: DomifyConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        source = inputs["graph"]
        entries = [source.entry(), *(i.entry() for role, i in inputs.items() if role != "graph")]
        result = run(config, source.read(("scene-graph", "dom")), entries)
        figures = {
            "objects": len(result.objects),
            "skipped_objects": len(result.skipped),
            "steps": config.steps,
            "episodes": config.episodes,
        }
        return Output({"dom": result.document}, figures=figures, warnings=list(result.warnings))


DOMIFY = DomifyStage()
