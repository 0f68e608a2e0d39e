"""The two capture layouts, one folder per node or a manifest's image lists, turned into a plan."""

from __future__ import annotations

import glob
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from real2sim.errors import InputError
from real2sim.ingest.manifest import MANIFEST_NAMES
from real2sim.ingest.names import inside, natural_key, node_id_of, plural
from real2sim.ingest.rejections import Reason, rejection_entry
from real2sim.ingest.walk import SYSTEM_FILES, Candidate, Plan, Walker, name_problem, shown_path
from real2sim.rooms import room_from_name

# Extensions that mark a file as meant to be a photo. They decide only which loose files at the
# top of a folders-layout capture count as photos and which unassigned files a manifest capture
# warns about; whether a file *is* an image is always decided by its content.
IMAGE_SUFFIXES = frozenset({
    ".jpg", ".jpeg", ".jpe", ".jfif", ".png", ".webp", ".heic", ".heif", ".avif", ".tif",
    ".tiff", ".bmp", ".gif", ".mpo",
})  # fmt: skip


def _room_for(node: str, manifest_nodes: Mapping[str, Any]) -> tuple[str | None, str | None]:
    """(room, where it came from): the manifest's, else the one the node's name gives, else none."""
    spec = manifest_nodes.get(node, {})
    if "room" in spec:
        return spec["room"], "manifest"
    room = room_from_name(node)
    return room, ("name" if room else None)


def plan_folders(
    photos: str, name: str, manifest: Mapping[str, Any] | None, walker: Walker, plan: Plan
) -> None:
    """Layout A: one node per immediate subfolder; loose top-level photos form one more node."""
    manifest_file = manifest["file"] if manifest else None
    folders, files = walker.listing(photos, None)
    files = [entry for entry in files if entry.name not in MANIFEST_NAMES]
    spelled: dict[str, str] = {}
    for entry in folders:
        node = node_id_of(entry.name)
        if node in spelled:
            raise InputError(
                f"{photos}: folders {spelled[node]!r} and {entry.name!r} give the same node id "
                f"{node!r} (they differ only in Unicode normalization); rename one."
            )
        spelled[node] = entry.name
        plan.nodes.append(node)
        plan.folders[node] = walker.relative(entry.path)
        plan.candidates.extend(walker.files_under(entry.path, node))
    if folders:
        loose = [entry for entry in files if Path(entry.name).suffix.lower() in IMAGE_SUFFIXES]
        if loose:
            if name in spelled:
                raise InputError(
                    f"{photos}: {plural(len(loose), 'photo')} directly in the folder would form "
                    f"a node {name!r}, but a subfolder has that name; move them into a subfolder."
                )
            plan.nodes.append(name)
            plan.warnings.append(
                f"{plural(len(loose), 'photo')} directly in the photo folder, not in a location "
                f"subfolder, form a node {name!r}. Move them into a subfolder per location, or "
                "assign them in a manifest."
            )
            plan.candidates.extend(Candidate(walker.relative(e.path), name, e.path) for e in loose)
    elif files:
        plan.nodes.append(name)
        plan.warnings.append(
            f"the photo folder has no location subfolders, so it is one node {name!r}. Put each "
            "location's photos in its own subfolder, or assign them in a manifest."
        )
        plan.candidates.extend(Candidate(walker.relative(e.path), name, e.path) for e in files)
    manifest_nodes = manifest["nodes"] if manifest else {}
    for node in manifest_nodes:
        if node not in plan.nodes:
            raise InputError(
                f"{manifest_file}: field 'nodes.{node}': no folder {node!r} in {photos} "
                f"(node folders: {', '.join(plan.nodes) or 'none'})."
            )
    plan.rooms = {node: _room_for(node, manifest_nodes) for node in plan.nodes}


def _matches(pattern: str, base: str, photos: str, where: str) -> list[tuple[str, bool]]:
    """(absolute path, named exactly?) for one entry of a node's ``images``."""
    if not pattern.strip():
        raise InputError(f"{where}: an empty path.")
    if os.path.isabs(pattern):
        raise InputError(
            f"{where}: {pattern!r} is absolute; give it relative to the manifest's folder."
        )
    if glob.has_magic(pattern):
        found = [
            (os.path.normpath(os.path.join(base, match)), False)
            for match in glob.glob(pattern, root_dir=base, recursive=True, include_hidden=False)
        ]
    else:
        target = os.path.normpath(os.path.join(base, pattern))
        if not os.path.lexists(target):
            raise InputError(f"{where}: {pattern!r}: no such file or folder.")
        found = [(target, True)]
    for target, _ in found:
        if not inside(target, photos):
            raise InputError(
                f"{where}: {pattern!r} leads outside the photo folder {photos} (to {target}); "
                "images must lie inside it."
            )
    return sorted(found)


def _refusal(target: str, photos_real: str, walker: Walker) -> str | None:
    """Why a file or folder the manifest names cannot be read as part of the capture: a name
    that is not one line of UTF-8, or a link that resolves outside the photo folder."""
    problem = name_problem(walker.relative(target))
    if problem is not None:
        return problem
    real = os.path.realpath(target)
    if not inside(real, photos_real):
        # The lexical check in _matches passed: a symbolic link on the way leads out.
        return (
            f"a symbolic link leads it to {real}, outside the photo folder; images must lie "
            "inside it (copy the photo into the folder instead)"
        )
    return None


def _admit(candidate: Candidate, photos_real: str, walker: Walker, plan: Plan) -> None:
    """``candidate`` onto the plan's files to examine, or, when it cannot be read, its
    rejection (with the reason) onto the plan's rejections."""
    problem = _refusal(candidate.absolute, photos_real, walker)
    if problem is None:
        plan.candidates.append(candidate)
        return
    plan.rejected.append(
        rejection_entry(shown_path(candidate.path), candidate.node, Reason.UNREADABLE, problem)
    )


def _listed(target: str, node: str, photos_real: str, walker: Walker) -> list[Candidate]:
    """The files ``target`` names: every file below a folder, or the file itself. A folder
    that cannot be read is one candidate, which _refusal then rejects."""
    if os.path.isdir(target) and _refusal(target, photos_real, walker) is None:
        return list(walker.files_under(target, node))
    return [Candidate(walker.relative(target), node, target)]


def plan_manifest(photos: str, manifest: Mapping[str, Any], walker: Walker, plan: Plan) -> None:
    """Layout B: the manifest's nodes claim files by path or glob pattern."""
    file = manifest["file"]
    base = os.path.dirname(os.path.abspath(file))
    photos_real = os.path.realpath(photos)
    claimed: dict[str, tuple[str, str]] = {}  # path -> (node, field that claimed it)
    for node in sorted(manifest["nodes"], key=natural_key):
        plan.nodes.append(node)
        for index, pattern in enumerate(manifest["nodes"][node]["images"]):
            field_name = f"nodes.{node}.images[{index}]"
            where = f"{file}: field '{field_name}'"
            matched = 0
            for target, exact in _matches(pattern, base, photos, where):
                if target == os.path.abspath(file) or walker.ignored(target):
                    continue
                if not exact and Path(target).name.casefold() in SYSTEM_FILES:
                    continue
                for candidate in _listed(target, node, photos_real, walker):
                    matched += 1
                    owner = claimed.get(candidate.path)
                    if owner is None:
                        claimed[candidate.path] = (node, field_name)
                        _admit(candidate, photos_real, walker, plan)
                    elif owner[0] != node:
                        raise InputError(
                            f"{where}: {candidate.path!r} is already assigned by {owner[1]}; "
                            "an image belongs to one node."
                        )
            if not matched:
                plan.warnings.append(f"{where}: {pattern!r} matches no file.")
    unassigned = [
        candidate.path
        for candidate in walker.files_under(photos, None, report=False)
        if candidate.path not in claimed and Path(candidate.path).suffix.lower() in IMAGE_SUFFIXES
    ]
    if unassigned:
        shown = ", ".join(unassigned[:5]) + (", ..." if len(unassigned) > 5 else "")
        plan.warnings.append(
            f"{file}: {plural(len(unassigned), 'photo')} in the photo folder not assigned to "
            f"any node ({shown}); add them to a node's images if they belong to the capture."
        )
    plan.rooms = {node: _room_for(node, manifest["nodes"]) for node in plan.nodes}


def check_folder_edges(manifest: Mapping[str, Any], plan: Plan, photos: str) -> None:
    """Folders layout: every edge of the manifest joins two node folders."""
    for index, edge in enumerate(manifest.get("edges", ())):
        for end in ("source", "target"):
            if edge[end] not in plan.nodes:
                raise InputError(
                    f"{manifest['file']}: field 'edges[{index}].{end}': {edge[end]!r} is not a "
                    f"node folder of {photos} (nodes: {', '.join(plan.nodes) or 'none'})."
                )
