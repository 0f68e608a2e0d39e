"""The reconstruction state cache: a run's model is used again while its key stays the same."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import Real2SimError
from real2sim.poses.cameras import CAMERA_MODEL, _CameraGroup, _Photo
from real2sim.poses.colmap import MODEL_DIRNAME, STATE_NAME, _ColmapJob, _reconstruct

if TYPE_CHECKING:
    from real2sim.poses.stage import PosesConfig

STATE_FORMAT = "real2sim/poses-state"
"""The ``format`` of ``reconstruction.json``, the key and the outcome of the last COLMAP run."""


def _reconstruction_key(
    config: PosesConfig, photos: Sequence[_Photo], groups: Mapping[str, _CameraGroup]
) -> str:
    import pycolmap

    return documents.sha256_json(
        {
            "pycolmap": pycolmap.__version__,
            "matcher": config.matcher,
            "max_image_size": config.max_image_size,
            "sequential_overlap": config.sequential_overlap
            if config.matcher == "sequential"
            else 0,
            "camera_mode": config.camera_mode,
            "seed": config.seed,
            "camera_model": CAMERA_MODEL,
            "photos": [
                [p.colmap_name, p.record["sha256"], p.record["working_copy"], p.group]
                for p in photos
            ],
            "groups": {label: dataclasses.asdict(group) for label, group in groups.items()},
        }
    )


def _load_state(work_dir: Path, key: str) -> dict[str, Any] | None:
    path = work_dir / STATE_NAME
    if not path.is_file() or not (work_dir / MODEL_DIRNAME / "images.bin").is_file():
        return None
    try:
        state = documents.read_json(path)
    except Real2SimError:
        return None
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        return None
    return state if state.get("key") == key else None


def _write_state(work_dir: Path, state: Mapping[str, Any]) -> None:
    import json

    with documents.atomic_writer(work_dir / STATE_NAME) as handle:
        handle.write(json.dumps(dict(state), indent=1, sort_keys=True) + "\n")


def _recover_model(job: _ColmapJob, force: bool) -> tuple[dict[str, Any], bool]:
    """The state of the model in ``job.work_dir``: reused when its key matches (unless
    ``force``), else made now; and whether it was reused."""
    key = _reconstruction_key(job.config, job.photos, job.groups)
    state = None if force else _load_state(job.work_dir, key)
    if state is not None:
        return state, True
    models, features = _reconstruct(job)
    state = {"format": STATE_FORMAT, "key": key, "models": models, "features": features}
    _write_state(job.work_dir, state)
    return state, False
