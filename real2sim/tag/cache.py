"""The per-image detection cache (real2sim/tag-cache): a re-run does not even load the model."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.document_rules import check_each, check_header, is_integer, is_number, is_sha256
from real2sim.errors import DocumentError, Real2SimError
from real2sim.tag.images import _Image

CACHE_KIND = "tag-cache"
CACHE_FORMAT = documents.FORMAT_PREFIX + CACHE_KIND
CACHE_VERSION = documents.CURRENT_VERSIONS[CACHE_KIND]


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


def _check_entry(entry: Mapping[str, Any], source: str) -> None:
    """What ``tag-cache.v1.schema.json`` checks, in Python: a tag run reads one entry per
    image, and jsonschema would take longer than the cached answer saves."""
    if entry.get("format") != CACHE_FORMAT:
        raise DocumentError(f"{source}: field 'format': expected {CACHE_FORMAT}.")
    check_header(entry, source)
    for name in ("key", "image"):
        if not is_sha256(entry.get(name)):
            raise DocumentError(f"{source}: field '{name}': must be a sha256 (64 hex digits).")
    if not isinstance(entry.get("working_copy"), str) or not entry["working_copy"]:
        raise DocumentError(f"{source}: field 'working_copy': must be a file name.")
    size = entry.get("working_size")
    if not (isinstance(size, list) and len(size) == 2 and all(_is_size(v) for v in size)):
        raise DocumentError(f"{source}: field 'working_size': must be [width, height] in pixels.")
    check_each(
        entry.get("detections"), _is_detection, source, "detections", "{class, confidence, box}"
    )


def _is_detection(found: Any) -> bool:
    return (
        isinstance(found, dict)
        and isinstance(found.get("class"), str)
        and is_number(found.get("confidence"))
        and isinstance(found.get("box"), list)
        and len(found["box"]) == 4
        and all(is_number(v) for v in found["box"])
    )


def _is_size(value: Any) -> bool:
    return is_integer(value) and value >= 1


def _read_cache(cache_dir: Path, key: str) -> dict[str, Any] | None:
    """The cached entry of ``key``; None when there is none or it cannot be trusted (missing,
    damaged, another version, an older private format): the image is then tagged again,
    which rewrites the entry."""
    path = _cache_path(cache_dir, key)
    if not path.is_file():
        return None
    try:
        entry = documents.read_document(path, expected=CACHE_KIND, schema_check=_check_entry)
    except Real2SimError:
        return None
    return entry if entry["key"] == key else None


def _write_cache(cache_dir: Path, key: str, image: _Image, found: Mapping[str, Any]) -> None:
    """Record what the model ``found`` on ``image`` (its working size and detections). The
    parameters it ran with are in the key (``params`` stays empty)."""
    entry = documents.new_document(
        CACHE_KIND,
        params={},
        inputs=[{"path": image.path, "sha256": image.sha256, "kind": "photo"}],
        key=key,
        image=image.sha256,
        working_copy=Path(image.working_copy).name,
        **found,
    )
    documents.write_document(entry, _cache_path(cache_dir, key))
