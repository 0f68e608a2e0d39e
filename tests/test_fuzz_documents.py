"""Hypothesis fuzzing of the document readers: random JSON values, random edits of the text of a
valid document, and random mutations of a valid DOM, scene graph and capture document, each
written to a file and read back. The outcome is a valid document (which writes back and reads
again unchanged) or a real2sim error, never another exception."""

from __future__ import annotations

import contextlib
import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers_graphs import lab_graph, scene_graph_document
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from real2sim import documents, domify, info
from real2sim.errors import Real2SimError
from real2sim.tag.cache import _check_entry

FUZZ = settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),  # NaN and infinities included: json.dumps writes them, the reader must refuse
    st.text(max_size=12),
    # values that mean something to a reader: formats, node ids, numbers beyond a float
    st.sampled_from(
        ("real2sim/dom", "real2sim/scene-graph", "real2sim/capture", "entrance", "sofa")
    ),
    st.sampled_from((1, 2, 10**308, -(10**400))),
)
json_values = st.recursive(
    scalars,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=20,
)


def _capture_document() -> dict[str, Any]:
    """A small valid capture: one node with one photo."""
    sha = "ab" * 32
    image = {
        "path": "desk/1.jpg",
        "node": "desk",
        "sha256": sha,
        "bytes": 1234,
        "mtime_ns": 1_700_000_000_000_000_000,
        "format": "JPEG",
        "width": 640,
        "height": 480,
        "exif": dict.fromkeys(
            ("datetime_original", "make", "model", "focal_length_mm", "focal_length_35mm")
        )
        | {"orientation": None},
        "working_copy": f"ab/{sha}-640x480.jpg",
        "working_width": 640,
        "working_height": 480,
        "scale": 1.0,
    }
    return documents.new_document(
        "capture",
        params={"max_size": 1600, "manifest": None, "layout": "folders"},
        name="lab",
        layout="folders",
        photos="lab",
        nodes=[{"id": "desk", "room": "Office", "room_source": "name", "images": ["desk/1.jpg"]}],
        images=[image],
        rejected=[],
        edges=[],
        scale=None,
        warnings=[],
    )


def _tag_cache_entry() -> dict[str, Any]:
    return documents.new_document(
        "tag-cache",
        params={},
        inputs=[{"path": "desk/1.jpg", "sha256": "ab" * 32, "kind": "photo"}],
        key="cd" * 32,
        image="ab" * 32,
        working_copy="ab" * 32 + "-640x480.jpg",
        working_size=[640, 480],
        detections=[
            {"class": "cup", "confidence": 0.75, "box": [1.5, 2.0, 30.0, 40.25]},
            {"class": "chair", "confidence": 0.5, "box": [0, 0, 640, 480]},
        ],
    )


def _valid_documents() -> dict[str, dict[str, Any]]:
    graph = scene_graph_document(lab_graph())
    config = domify.DomifyConfig(scenario="semi-routine", steps=6, episodes=2, seed=1)
    found = {
        "scene-graph": graph,
        "dom": domify.run(config, graph).document,
        "capture": _capture_document(),
        "tag-cache": _tag_cache_entry(),
    }
    for document in found.values():
        documents.validate_document(document)
    return found


VALID = _valid_documents()


def _places(value: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every path inside ``value`` (of an object's value or a list's item)."""
    if isinstance(value, dict):
        for key, child in value.items():
            yield (*path, key)
            yield from _places(child, (*path, key))
    elif isinstance(value, list):
        for index, child in enumerate(value):
            yield (*path, index)
            yield from _places(child, (*path, index))


@st.composite
def mutated_documents(draw: Any, kinds: tuple[str, ...] = tuple(sorted(VALID))) -> dict[str, Any]:
    """A valid document with one to three random edits: a value replaced by a random JSON
    value, a key or item deleted, an item duplicated, or a key added."""
    document = copy.deepcopy(VALID[draw(st.sampled_from(kinds))])
    for _ in range(draw(st.integers(1, 3))):
        places = list(_places(document))
        if not places:
            break
        *parent_path, last = draw(st.sampled_from(places))
        parent = document
        for part in parent_path:
            parent = parent[part]
        action = draw(st.sampled_from(("replace", "delete", "duplicate", "add")))
        if action == "replace":
            parent[last] = draw(json_values)
        elif action == "delete":
            del parent[last]
        elif action == "duplicate" and isinstance(parent, list):
            parent.insert(last, copy.deepcopy(parent[last]))
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(json_values)
    return document


@st.composite
def edited_texts(draw: Any) -> str:
    """The text of a valid document with a slice deleted, repeated or replaced by junk."""
    text = documents.dumps(VALID[draw(st.sampled_from(sorted(VALID)))])
    start = draw(st.integers(0, len(text)))
    end = draw(st.integers(start, min(len(text), start + 200)))
    junk = draw(st.text(alphabet='{}[]",:0123456789-eE.NaInfitylu\\ ', max_size=20))
    how = draw(st.sampled_from(("delete", "repeat", "replace")))
    middle = {"delete": "", "repeat": text[start:end] * 2, "replace": junk}[how]
    return text[:start] + middle + text[end:]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def assert_valid_or_refused(folder: Path, text: str) -> None:
    """Read ``text`` as a document file: a real2sim error, or a document that writes back
    and reads again unchanged and can be summarised."""
    path = folder / "fuzzed.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        document = documents.read_document(path)
    except Real2SimError:
        return
    again = documents.write_document(document, folder / "again.json")
    assert documents.read_document(again) == document
    info.summarise(document)


@FUZZ
@given(value=json_values)
def test_random_json_is_a_document_or_a_real2sim_error(folder: Path, value: Any) -> None:
    assert_valid_or_refused(folder, json.dumps(value))


@FUZZ
@given(text=edited_texts())
def test_edited_text_is_a_document_or_a_real2sim_error(folder: Path, text: str) -> None:
    assert_valid_or_refused(folder, text)


@FUZZ
@given(document=mutated_documents())
def test_mutated_documents_are_valid_or_a_real2sim_error(folder: Path, document: Any) -> None:
    # in memory first, as a stage hands a document to write_document ...
    try:
        documents.validate_document(document, source="<mutated>")
        documents.write_document(document, folder / "written.json")
    except Real2SimError:
        pass
    # ... then as a file, as validate reads it
    assert_valid_or_refused(folder, json.dumps(document))


@FUZZ
@given(document=mutated_documents())
def test_check_dom_gives_a_real2sim_error_or_passes(document: Any) -> None:
    with contextlib.suppress(Real2SimError):
        documents.check_dom(document, source="<mutated>")


def _verdict(check: Any) -> bool:
    try:
        check()
    except Real2SimError:
        return False
    return True


@FUZZ
@given(entry=mutated_documents(kinds=("tag-cache",)))
def test_the_tag_cache_check_accepts_what_its_schema_accepts(entry: Any) -> None:
    # tag reads its cache with a Python check instead of jsonschema (speed): they must agree
    assume(isinstance(entry, dict) and entry.get("format") == "real2sim/tag-cache")
    by_schema = _verdict(lambda: documents.validate_document(entry))
    by_python = _verdict(lambda: documents.validate_document(entry, schema_check=_check_entry))
    assert by_schema == by_python, entry
