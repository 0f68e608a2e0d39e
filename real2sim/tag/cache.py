"""The per-image detection cache (real2sim/tag-cache): a re-run does not even load the model."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.tag.images import _Image

CACHE_FORMAT = "real2sim/tag-cache"
CACHE_VERSION = 1


def _cache_key(image: _Image, params: Mapping[str, Any]) -> str:
    # The working copy's name and size are part of the key: the same photo downscaled
    # differently (another --max-size) is a different input to the model.
    return documents.sha256_json(
        {
            "cache": CACHE_VERSION,
            "image": image.sha256,
            "working_copy": {
                "name": Path(image.working_copy).name,
                "bytes": image.file.stat().st_size,
            },
            # The model by content: a renamed or moved copy of the same file shares the cache.
            "params": {name: value for name, value in params.items() if name != "model"},
        }
    )


def _cache_path(cache_dir: Path, key: str) -> Path:
    return cache_dir / key[:2] / f"{key}.json"


def _read_cache(cache_dir: Path, key: str) -> dict[str, Any] | None:
    try:
        entry = json.loads(_cache_path(cache_dir, key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # missing or damaged: tag the image again, which rewrites the entry
    if (
        not isinstance(entry, dict)
        or entry.get("format") != CACHE_FORMAT
        or entry.get("version") != CACHE_VERSION
        or entry.get("key") != key
        or not isinstance(entry.get("detections"), list)
        or not isinstance(entry.get("working_size"), list)
    ):
        return None
    return entry


def _write_cache(cache_dir: Path, key: str, image: _Image, found: Mapping[str, Any]) -> None:
    entry = {
        "format": CACHE_FORMAT,
        "version": CACHE_VERSION,
        "key": key,
        "image": image.sha256,
        "working_copy": Path(image.working_copy).name,
        **found,
    }
    with documents.atomic_writer(_cache_path(cache_dir, key)) as handle:
        handle.write(json.dumps(entry, sort_keys=True, allow_nan=False))
