"""Perception in the benchmark (``evaluate --perception``): which objects the detector that tagged
the capture finds at each node, in the node's composite views, and the DOMs as seen through it.

The rules (docs/evaluate.md, "Perception"):

* An object is **detectable at a node** when the same YOLO detects it (IoU >= ``MATCH_IOU``
  with the pasted box, :func:`real2sim.render.redetections`) in at least one of the node's
  composite views of it: standing at the node, the agent can look around.
* A node **without a composite** of an object (none of its views has a place the object can
  rest on, or the object was never composited into the DOM's graph) is a node where the
  object is never found; the results list such nodes per object.
* The DOMs are then scored as the detector sees them (:meth:`DomView.perceived`): finding, the
  agents' observations and the optimum alike. Privileged agents still read the true positions.
  SR is against the optimum of that world (``|O*|`` seen through the detector).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import workspace as workspaces
from real2sim.errors import InputError, WorkspaceError
from real2sim.evaluate.aggregate import (
    end_to_end_sr,
    navigation_table,
    perception_side_by_side,
    summarise,
)
from real2sim.strict_json import cut

if TYPE_CHECKING:
    from real2sim.evaluate.sources import EvaluationSources
    from real2sim.evaluate.task import DomView

PERCEPTIONS: tuple[str, ...] = ("perfect", "detector", "both")
"""``--perception``: perfect (every object at the agent's node is found), detector, or both."""
MATCH_IOU = 0.5
"""The IoU a detection needs with the pasted box (``real2sim.render.MATCH_IOU``, kept equal by a
test; written here so that the evaluation need not import the render package)."""
RULE = (
    "an object is found at a node only if the detector that tagged the capture detects it "
    f"(IoU >= {MATCH_IOU} with the pasted box) in at least one of the node's composite views of "
    "it; where a DOM puts an object at a node without a composite of it, it is not found there"
)
OPTIMUM = (
    "perceived: |O*| is the most any trajectory finds through the same detector, so SR scores "
    "the navigation with that detector; what perception loses shows in found and in the "
    "detection rates"
)


def check_perception(value: str) -> str:
    """``value`` normalised; InputError naming the choices for anything else."""
    chosen = value.strip().lower()
    if chosen not in PERCEPTIONS:
        raise InputError(f"--perception {cut(value)}: use one of {', '.join(PERCEPTIONS)}.")
    return chosen


def scored_as(perception: str) -> tuple[str, ...]:
    """The perceptions a run scores, the table's first: ("perfect",), ("detector",) or both."""
    return ("perfect", "detector") if perception == "both" else (perception,)


@dataclass(frozen=True)
class GraphPerception:
    """What the detector finds at the nodes of one graph."""

    views: Mapping[tuple[str, str], tuple[int, int]]
    """Per (node, object) with a composite: (composite views it was detected in, views)."""
    composited: tuple[str, ...]
    """The objects composited into the graph (the others are found nowhere)."""

    def detectable(self, node: str, name: str) -> bool:
        return self.views.get((node, name), (0, 0))[0] > 0

    def see(self, view: DomView) -> DomView:
        """``view`` as the detector sees it: each node finds only what is detectable there."""
        visible = [
            sum(1 << k for k, name in enumerate(view.objects) if self.detectable(node, name))
            for node in view.node_ids
        ]
        return view.perceived(visible, f"{view.source} as the detector sees it")

    def objects(
        self, graph: int, group: Mapping[str, Mapping[str, Any]], episodes: int
    ) -> list[dict[str, Any]]:
        """Per object of the scored DOMs: composites and nodes detected, and the nodes where
        the DOMs put it (in the first ``episodes``) without a composite of it."""
        static = group["static"]
        nodes = [str(node["id"]) for node in static["graph"]["nodes"]]
        placed = _placed(group, episodes)
        rows = []
        for entry in static["objects"]:
            name = str(entry["name"])
            mine = {node: self.views[(node, name)] for node in nodes if (node, name) in self.views}
            composites = sum(total for _, total in mine.values())
            detected = sum(hits for hits, _ in mine.values())
            rows.append(
                {
                    "graph": graph,
                    "object": name,
                    "composited": name in self.composited,
                    "composites": composites,
                    "detected": detected,
                    "rate": round(detected / composites, 4) if composites else None,
                    "nodes": len(mine),
                    "nodes_detected": sum(1 for hits, _ in mine.values() if hits),
                    "nodes_placed": len(placed[name]),
                    "without_composite": [n for n in nodes if n in placed[name] and n not in mine],
                }
            )
        return rows


def _placed(group: Mapping[str, Mapping[str, Any]], episodes: int) -> dict[str, set[str]]:
    """Per object, the nodes the group's DOMs put it at in their first ``episodes``."""
    placed: dict[str, set[str]] = defaultdict(set)
    for document in group.values():
        for episode in document["episodes"][:episodes]:
            for name, path in episode["paths"].items():
                placed[str(name)].update(str(node) for node in path)
    return placed


# --------------------------------------------------------------------------- the checks


def composited_objects(document: Mapping[str, Any]) -> list[str]:
    """The DOM's objects that ``real2sim composite`` pasted into its graph, in DOM order."""
    pasted = {
        entry.get("object")
        for node in document["graph"]["nodes"]
        for entry in node.get("images") or ()
        if isinstance(entry, Mapping) and entry.get("synthetic")
    }
    return [str(entry["name"]) for entry in document["objects"] if entry["name"] in pasted]


def _has_photos(document: Mapping[str, Any]) -> bool:
    return any(
        isinstance(entry, Mapping) and not entry.get("synthetic")
        for node in document["graph"]["nodes"]
        for entry in node.get("images") or ()
    )


def check_sources(sources: EvaluationSources) -> None:
    """Before any work: every DOM has node photos and composites, and a workspace that holds
    them. InputError naming the DOM and what to do otherwise."""
    for path, document in _files(sources):
        shown = cut(str(path))
        if not _has_photos(document):
            raise InputError(
                f"--perception detector: {shown}: its nodes have no photos (a Matterport3D "
                "scan has none here), so there is nothing to detect objects in. Use "
                "--perception perfect, or evaluate a DOM of photos: 'real2sim build PHOTOS', "
                "'real2sim composite --object NAME', 'real2sim domify'."
            )
        if not composited_objects(document):
            objects = ", ".join(str(entry["name"]) for entry in document["objects"])
            raise InputError(
                f"--perception detector: {shown}: none of its objects ({cut(objects)}) was "
                "composited into its photos, so the detector has nothing to find. Run "
                "'real2sim composite --object NAME' for them, then 'real2sim domify', and "
                "evaluate the new DOM."
            )
    _workspace(sources)


def _files(sources: EvaluationSources) -> list[tuple[Path, Mapping[str, Any]]]:
    """Every DOM file of the run with its document (InputError when they are not known)."""
    if len(sources.group_paths) != len(sources.groups):
        raise InputError(
            "--perception detector needs the DOM files the graphs were read from; load them "
            "with real2sim.evaluate.stage.load (or sources.load_from_files)."
        )
    return [
        (path, document)
        for paths, group in zip(sources.group_paths, sources.groups, strict=True)
        for path, document in zip(paths, group.values(), strict=True)
    ]


def _workspace(sources: EvaluationSources) -> workspaces.Workspace:
    """The DOMs' workspace: the run's, else the one found from here."""
    if sources.workspace is not None:
        return sources.workspace
    try:
        return workspaces.discover()
    except WorkspaceError:
        raise InputError(
            f"--perception detector: {cut(str(sources.paths[0]))} is not in a workspace and "
            "none was found from here, so its photos are unknown; give --workspace (the one it "
            "was domified in)."
        ) from None


# --------------------------------------------------------------------------- the detections


def detect(sources: EvaluationSources, model: str | None) -> list[GraphPerception]:
    """Per graph of ``sources``, what the detector finds at each node (cached per (node,
    object, view) in the workspace, so a second run runs no model)."""
    from real2sim.render import redetections

    workspace = _workspace(sources)
    _files(sources)
    found = []
    for paths, group in zip(sources.group_paths, sources.groups, strict=True):
        seen: dict[tuple[str, str, str], bool] = {}
        composited: list[str] = []
        for path, document in zip(paths, group.values(), strict=True):
            names = composited_objects(document)
            composited += [name for name in names if name not in composited]
            try:
                detections = redetections(path, workspace, model, tuple(names))
            except InputError as error:
                raise InputError(f"--perception detector: {error}") from None
            seen.update({key: entry.detected for key, entry in detections.items()})
        views: dict[tuple[str, str], tuple[int, int]] = {}
        for (node, name, _), detected in sorted(seen.items()):
            hits, total = views.get((node, name), (0, 0))
            views[(node, name)] = (hits + detected, total + 1)
        found.append(GraphPerception(views, tuple(composited)))
    return found


# --------------------------------------------------------------------------- the results


def shared_progress(
    progress: Callable[[int, int], None] | None, total: int, parts: Sequence[str]
) -> Callable[[str], Callable[[int, int], None] | None]:
    """One progress callback per scored perception, counting into one ``total``."""
    if progress is None or len(parts) == 1:
        return lambda _part: progress
    done = dict.fromkeys(parts, 0)

    def of(part: str) -> Callable[[int, int], None]:
        def report(count: int, _total: int) -> None:
            done[part] = count
            progress(sum(done.values()), total)

        return report

    return of


def results_entry(
    perception: str,
    graphs: Sequence[GraphPerception],
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    episodes: int,
    records: Mapping[str, list[dict[str, Any]]],
    names: Sequence[str],
    scenarios: Sequence[str],
) -> dict[str, Any]:
    """The results document's ``perception``: the rule, per-object detection and, with both
    perceptions, the detector's table, summary and records and the two side by side."""
    rows = [
        row
        for index, (seen, group) in enumerate(zip(graphs, groups, strict=True))
        for row in seen.objects(index, group, episodes)
    ]
    episodes_scored = {
        (r["graph"], r["scenario"], r["start"], r["episode"]): r["optimum"]
        for r in records["detector"]
    }
    entry: dict[str, Any] = {
        "mode": perception,
        "rule": RULE,
        "optimum": OPTIMUM,
        "objects": rows,
        "episodes": len(episodes_scored),
        "unfindable_episodes": sum(1 for value in episodes_scored.values() if value == 0),
    }
    if perception == "both":
        detector = records["detector"]
        summary = summarise(detector, names, scenarios, len(groups))
        entry["detector"] = {
            "table": navigation_table(detector, names, scenarios),
            "summary": summary,
            "records": detector,
        }
        perfect = summarise(records["perfect"], names, scenarios, len(groups))
        end_to_end = end_to_end_sr(records["perfect"], detector)
        entry["side_by_side"] = perception_side_by_side(perfect, summary, end_to_end)
    return entry


def perception_warnings(entry: Mapping[str, Any], labels: Sequence[str]) -> list[str]:
    """What a reader of a detector run must know: objects found nowhere, nodes without a
    composite of an object the DOMs put there."""
    found: list[str] = []
    if entry["unfindable_episodes"]:
        found.append(
            f"{entry['unfindable_episodes']} of {entry['episodes']} (scenario, start, episode) "
            "leave the detector nothing to find (|O*| = 0 seen through it): they score SR 100 by "
            "the definition; read found beside SR."
        )
    for row in entry["objects"]:
        name = cut(row["object"])
        where = f"{labels[row['graph']]}: {name}"
        if not row["composited"]:
            found.append(
                f"{where}: never composited into the photos, so it is found nowhere with "
                f"--perception detector; run 'real2sim composite --object {name}', then "
                "'real2sim domify'."
            )
            continue
        if row["without_composite"]:
            nodes = cut(", ".join(row["without_composite"]))
            found.append(
                f"{where}: no composite of it at {nodes}, where the DOMs put it: not found "
                "there with --perception detector."
            )
        if row["composites"] and not row["nodes_detected"]:
            found.append(
                f"{where}: the detector finds it in none of its {row['composites']} composites, "
                "so it is found nowhere; an episode where nothing can be found scores SR 100."
            )
    return found
