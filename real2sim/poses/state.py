"""The reconstruction state cache: a run's model is used again while its key stays the same."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import Real2SimError
from real2sim.poses.cameras import CAMERA_MODEL, _CameraGroup, _Photo, resolved_camera_mode
from real2sim.poses.colmap import STATE_NAME, _ColmapJob, _reconstruct, model_folder

if TYPE_CHECKING:
    from real2sim.poses.stage import PosesConfig

STATE_KIND = "poses-state"
STATE_FORMAT = documents.FORMAT_PREFIX + STATE_KIND
"""The ``format`` of ``reconstruction.json``, the key and the outcome of the last COLMAP run."""


def _database_key(
    config: PosesConfig, photos: Sequence[_Photo], groups: Mapping[str, _CameraGroup]
) -> str:
    """What the features and matches in database.db depend on: everything but the mapper."""
    import pycolmap

    return documents.sha256_json(
        {
            "pycolmap": pycolmap.__version__,
            "matcher": config.matcher,
            "max_image_size": config.max_image_size,
            "sequential_overlap": config.sequential_overlap
            if config.matcher == "sequential"
            else 0,
            # The mode auto stands for: auto keeps the keys of the mode it resolves to.
            "camera_mode": resolved_camera_mode(config.camera_mode, config.mapper),
            "seed": config.seed,
            "camera_model": CAMERA_MODEL,
            "photos": [
                [p.colmap_name, p.record["sha256"], p.record["working_copy"], p.group]
                for p in photos
            ],
            "groups": {label: dataclasses.asdict(group) for label, group in groups.items()},
        }
    )


def _reconstruction_key(config: PosesConfig, database_key: str) -> str:
    """What the model depends on: the features and matches, and the mapper. The incremental
    mapper keeps the key it had before there was a choice, so that older models stay valid."""
    if config.mapper == "incremental":
        return database_key
    return documents.sha256_json({"database": database_key, "mapper": config.mapper})


def _load_state(work_dir: Path, key: str) -> dict[str, Any] | None:
    """The state of the model in ``work_dir`` if it was made with ``key``; None when there is
    none or it cannot be trusted (damaged, another version, an older private format): the
    model is then made again."""
    path = work_dir / STATE_NAME
    if not path.is_file() or not (work_dir / model_folder(key) / "images.bin").is_file():
        return None
    try:
        state = documents.read_document(path, expected=STATE_KIND)
    except Real2SimError:
        return None
    return state if state["key"] == key else None


def _write_state(work_dir: Path, state: Mapping[str, Any]) -> None:
    documents.write_document(state, work_dir / STATE_NAME)


def _new_state(
    job: _ColmapJob,
    key: str,
    models: list[dict[str, Any]],
    features: dict[str, int],
    mapping_warnings: Sequence[str] = (),
) -> dict[str, Any]:
    """The poses-state document of a run: the photos it read, the key, the models found, what
    the mapper warned about."""
    photos = [
        {"path": photo.path, "sha256": photo.record["sha256"], "kind": "photo"}
        for photo in job.photos
    ]
    return documents.new_document(
        STATE_KIND,
        params={},
        inputs=photos,
        key=key,
        models=models,
        features=features,
        mapping_warnings=list(mapping_warnings),
    )


def _recover_model(job: _ColmapJob, force: bool) -> tuple[dict[str, Any], bool]:
    """The state of the model in ``job.work_dir``: reused when its key matches (unless
    ``force``), else made now; and whether it was reused."""
    database_key = _database_key(job.config, job.photos, job.groups)
    key = _reconstruction_key(job.config, database_key)
    state = None if force else _load_state(job.work_dir, key)
    if state is not None:
        return state, True
    models, features, mapping_warnings = _reconstruct(job, database_key, force, key)
    state = _new_state(job, key, models, features, mapping_warnings)
    _write_state(job.work_dir, state)
    return state, False
