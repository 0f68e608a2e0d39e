"""Hostile capture manifests: alias bombs, NaN and infinite distances, keys given twice, huge
integers, deep nesting, huge values in messages, supports that are no box or in no photo. Each
is refused in a moment, in one line that names the file and the field, before a workspace is
made; fuzzed manifests give a manifest or a real2sim error, never another exception."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from real2sim import ingest
from real2sim.errors import InputError, Real2SimError
from real2sim.rooms import ROOMS

FUZZ = settings(
    max_examples=80,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

# 306 bytes: nodes.desk.images is eight levels of nine aliases, 43 million file names in all.
ALIAS_BOMB = """\
nodes:
 desk:
  images: [&a [photo.jpg,a,a,a,a,a,a,a,a],
   &b [*a,*a,*a,*a,*a,*a,*a,*a,*a],
   &c [*b,*b,*b,*b,*b,*b,*b,*b,*b],
   &d [*c,*c,*c,*c,*c,*c,*c,*c,*c],
   &e [*d,*d,*d,*d,*d,*d,*d,*d,*d],
   &f [*e,*e,*e,*e,*e,*e,*e,*e,*e],
   &g [*f,*f,*f,*f,*f,*f,*f,*f,*f],
   [*g,*g,*g,*g,*g,*g,*g,*g,*g]]
"""

TWO_NODES_JSON = '{"nodes": {"a": {"images": ["one.jpg"]}, "b": {"images": ["two.jpg"]}}, '
TWO_NODES_YAML = "nodes:\n  a: {images: [one.jpg]}\n  b: {images: [two.jpg]}\n"
TWO_NODES_TOML = '[nodes.a]\nimages = ["one.jpg"]\n[nodes.b]\nimages = ["two.jpg"]\n'

# name -> (manifest file, its text, fragments of the one error line)
REFUSED = {
    "alias bomb": (
        "capture.yaml",
        ALIAS_BOMB,
        ["capture.yaml: field 'nodes.desk.images[0]'", "anchors and aliases", "not accepted"],
    ),
    "NaN distance": (
        "capture.json",
        TWO_NODES_JSON + '"edges": [{"source": "a", "target": "b", "distance": NaN}]}',
        ["capture.json: field 'edges[0].distance'", "nan is not a number"],
    ),
    "infinite distance": (
        "capture.yaml",
        TWO_NODES_YAML + "edges:\n  - {source: a, target: b, distance: .inf}\n",
        ["capture.yaml: field 'edges[0].distance'", "inf is not a number"],
    ),
    "infinite TOML distance": (
        "capture.toml",
        TWO_NODES_TOML + '[[edges]]\nsource = "a"\ntarget = "b"\ndistance = inf\n',
        ["capture.toml: field 'edges[0].distance'", "inf is not a number"],
    ),
    "overflowing distance": (
        "capture.json",
        TWO_NODES_JSON + '"edges": [{"source": "a", "target": "b", "distance": 1e999}]}',
        ["capture.json: field 'edges[0].distance'", "inf is not a number"],
    ),
    "5000-digit integer": (
        "capture.json",
        TWO_NODES_JSON + '"scale": {"between": ["a", "b"], "distance": ' + "7" * 5000 + "}}",
        ["capture.json: field 'scale.distance'", "an integer of 5000 digits is out of range"],
    ),
    "5000-digit YAML integer": (
        "capture.yaml",
        TWO_NODES_YAML + "scale: {between: [a, b], distance: " + "7" * 5000 + "}\n",
        ["capture.yaml: field 'scale.distance'", "5000 characters is out of range"],
    ),
    "integer too big for a float": (
        "capture.yaml",
        TWO_NODES_YAML + "scale: {between: [a, b], distance: " + "9" * 400 + "}\n",
        ["capture.yaml: field 'scale.distance'", "out of range"],
    ),
    "100k-deep JSON": (
        "capture.json",
        '{"nodes": {"a": {"images": ' + "[" * 100_000 + "]" * 100_000 + "}}}",
        ["capture.json: nested more than 32 levels deep"],
    ),
    "100k-deep YAML": (
        "capture.yaml",
        "nodes: {a: {images: " + "[" * 100_000 + "]" * 100_000 + "}}\n",
        ["capture.yaml: field 'nodes.a.images", "nested more than 32 levels deep"],
    ),
    "100k-deep TOML": (
        "capture.toml",
        "[nodes.a]\nimages = " + "[" * 100_000 + "]" * 100_000 + "\n",
        ["capture.toml: nested more than 32 levels deep"],
    ),
    "node given twice": (
        "capture.yaml",
        "nodes:\n  a: {images: [one.jpg]}\n  b: {images: [two.jpg]}\n  a: {images: [two.jpg]}\n",
        ["capture.yaml: field 'nodes.a': the key 'a' is given twice"],
    ),
    "room given twice (JSON)": (
        "capture.json",
        '{"nodes": {"a": {"images": ["one.jpg"], "room": "Office", "room": "Gym"}}}',
        ["capture.json: field 'nodes.a.room': the key 'room' is given twice"],
    ),
    # Supports marked in the photos (one.jpg and two.jpg are 64x48).
    "support in a file not a photo of the capture": (
        "capture.yaml",
        "supports:\n  capture.yaml:\n    - {class: counter, box: [0, 0, 10, 10]}\n",
        ["capture.yaml: field 'supports.capture.yaml': 'capture.yaml' is not one of the capture's"],
    ),
    "support in a photo outside the folder": (
        "capture.yaml",
        "supports:\n  ../one.jpg:\n    - {class: counter, box: [0, 0, 10, 10]}\n",
        ["field 'supports.../one.jpg': '../one.jpg' is not inside the photo folder"],
    ),
    "support in the photo folder itself": (
        "capture.yaml",
        "supports:\n  .:\n    - {class: counter, box: [0, 0, 10, 10]}\n",
        ["field 'supports..': '.' is not inside the photo folder"],
    ),
    "support box outside the photo": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: counter, box: [0, 0, 100, 10]}\n",
        [
            "capture.yaml: field 'supports.one.jpg[0].box': [0, 0, 100, 10] is outside the photo",
            "(64x48 pixels, upright)",
            "x within 0..64 and y within 0..48",
        ],
    ),
    "support box upside down": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: shelf, box: [10, 20, 30, 5]}\n",
        ["field 'supports.one.jpg[0].box': [10, 20, 30, 5] is not a box", "0 <= y0 < y1"],
    ),
    "support box of three numbers": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: shelf, box: [1, 2, 3]}\n",
        ["field 'supports.one.jpg[0].box': [1, 2, 3] is too short", "four numbers [x0, y0"],
    ),
    "negative support box": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: shelf, box: [-1, 2, 3, 4]}\n",
        ["field 'supports.one.jpg[0].box[0]': -1 is less than the minimum of 0"],
    ),
    "NaN in a support box": (
        "capture.json",
        '{"supports": {"one.jpg": [{"class": "shelf", "box": [0, NaN, 1, 1]}]}}',
        ["capture.json: field 'supports.one.jpg[0].box[1]'", "nan is not a number"],
    ),
    "text in a support box": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: shelf, box: [0, '1', 2, 3]}\n",
        ["field 'supports.one.jpg[0].box[1]': '1' is not of type 'number'", "four numbers"],
    ),
    "blank support class": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: '  ', box: [0, 0, 10, 10]}\n",
        ["field 'supports.one.jpg[0].class': the class is blank; name the support"],
    ),
    "support without a class": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {box: [0, 0, 10, 10]}\n",
        ["field 'supports.one.jpg[0]': 'class' is a required property"],
    ),
    "huge support class": (
        "capture.yaml",
        "supports:\n  one.jpg:\n    - {class: " + "x" * 100_000 + ", box: [0, 0, 1, 1]}\n",
        ["field 'supports.one.jpg[0].class': 'xxxx", "is not a support class", "1 to 100"],
    ),
    "photo named twice in supports": (
        "capture.yaml",
        "supports:\n  one.jpg: []\n  ./one.jpg:\n    - {class: shelf, box: [0, 0, 1, 1]}\n",
        ["field 'supports../one.jpg': names the photo 'one.jpg' a second time"],
    ),
    "supports not a mapping": (
        "capture.yaml",
        "supports: [one.jpg]\n",
        ["capture.yaml: field 'supports': ['one.jpg'] is not of type 'object'"],
    ),
}


def make_photos(folder: Path) -> Path:
    """Two small distinct JPEGs, one.jpg and two.jpg."""
    folder.mkdir(parents=True)
    for seed, name in enumerate(("one.jpg", "two.jpg")):
        pixels = np.random.default_rng(seed).integers(0, 255, (48, 64, 3), dtype=np.uint8)
        Image.fromarray(pixels).save(folder / name)
    return folder


def real2sim(*args: Any, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` in ``cwd``; a run that outlives ``timeout`` fails the test."""
    command = [sys.executable, "-m", "real2sim", *map(str, args)]
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_hostile_manifest_is_refused_before_a_workspace_is_made(tmp_path: Path, case: str) -> None:
    name, text, fragments = REFUSED[case]
    photos = make_photos(tmp_path / "photos")
    (photos / name).write_text(text, encoding="utf-8")
    start = time.perf_counter()
    result = real2sim("ingest", photos, cwd=tmp_path)
    elapsed = time.perf_counter() - start
    assert result.returncode == 1, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], (fragment, errors[0])
    assert len(errors[0]) < 600
    assert not (photos / ".real2sim").exists()  # no half-made workspace left behind
    assert elapsed < 30, elapsed


def test_the_alias_bomb_is_refused_in_milliseconds(tmp_path: Path) -> None:
    # Before: 103 s and 2.8 GB (jsonschema's message held the expanded value), or a MemoryError.
    assert len(ALIAS_BOMB.encode()) == 306
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(ALIAS_BOMB, encoding="utf-8")
    start = time.perf_counter()
    with pytest.raises(InputError, match="anchors and aliases"):
        ingest.read_manifest(manifest)
    assert time.perf_counter() - start < 0.5


def test_a_schema_message_never_holds_a_huge_value_in_full(tmp_path: Path) -> None:
    manifest = tmp_path / "capture.json"
    manifest.write_text(json.dumps({"nodes": {"a": "x" * 100_000}}), encoding="utf-8")
    with pytest.raises(InputError, match=r"field 'nodes\.a': 'xxxx") as caught:
        ingest.read_manifest(manifest)
    assert len(str(caught.value)) < 600 and "..." in str(caught.value)


def test_a_huge_room_name_is_cut_in_the_message(tmp_path: Path) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(f"nodes:\n  a: {{room: {'Attic' * 20_000}}}\n", encoding="utf-8")
    with pytest.raises(InputError, match="is not a room") as caught:
        ingest.read_manifest(manifest)
    assert len(str(caught.value)) < 600


def test_a_manifest_larger_than_a_hand_written_one_is_refused(tmp_path: Path) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text("# padding\n" * 500_000, encoding="utf-8")
    with pytest.raises(InputError, match="larger than 4 MiB"):
        ingest.read_manifest(manifest)


# --------------------------------------------------------------------------- fuzzing

KEYS = ["nodes", "edges", "scale", "images", "room", "source", "target", "distance", "between"]
KEYS += ["supports", "class", "box", "one.jpg"]
json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats()
    | st.sampled_from(["a", "b", "one.jpg", "*.jpg", "Kitchen", "2", "", "m"])
    | st.text(max_size=6),
    lambda children: (
        st.lists(children, max_size=4)
        | st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), children, max_size=4)
    ),
    max_leaves=24,
)


def assert_valid_manifest(manifest: dict[str, Any]) -> None:
    assert isinstance(manifest["nodes"], dict)
    for node, spec in manifest["nodes"].items():
        assert isinstance(node, str) and node
        assert spec.get("room") is None or spec["room"] in ROOMS
        assert all(isinstance(image, str) for image in spec.get("images", []))
    for edge in manifest.get("edges", []):
        assert isinstance(edge["source"], str) and isinstance(edge["target"], str)
        assert edge["distance"] is None or edge["distance"] >= 0
    if "scale" in manifest:
        assert manifest["scale"]["distance"] > 0
    for view, marks in manifest.get("supports", {}).items():
        assert isinstance(view, str) and view
        for mark in marks:
            assert mark["class"] == mark["class"].strip() != ""
            x0, y0, x1, y1 = mark["box"]
            assert 0 <= x0 < x1 and 0 <= y0 < y1


def read_or_refuse(manifest: Path) -> None:
    try:
        assert_valid_manifest(ingest.read_manifest(manifest))
    except Real2SimError as error:
        assert "\n" not in str(error) and str(error).startswith(str(manifest))
        assert len(str(error)) < 1000


@FUZZ
@given(value=json_values, suffix=st.sampled_from([".json", ".yaml"]))
def test_fuzzed_manifests_give_a_manifest_or_a_real2sim_error(
    tmp_path: Path, value: Any, suffix: str
) -> None:
    manifest = tmp_path / f"capture{suffix}"
    text = json.dumps(value) if suffix == ".json" else yaml.safe_dump(value)
    manifest.write_text(text, encoding="utf-8")
    read_or_refuse(manifest)


@FUZZ
@given(
    nodes=st.dictionaries(
        st.sampled_from(["a", "b", "2", "desk"]) | st.integers(0, 3),
        st.fixed_dictionaries(
            {},
            optional={
                "images": json_values | st.lists(st.sampled_from(["one.jpg", "*.jpg"])),
                "room": json_values | st.sampled_from(ROOMS),
            },
        ),
        max_size=3,
    ),
    edges=st.lists(
        st.fixed_dictionaries(
            {"source": st.sampled_from(["a", "b", "c", 2]), "target": st.sampled_from(["a", "b"])},
            optional={"distance": json_values},
        ),
        max_size=3,
    ),
)
def test_fuzzed_manifest_shapes_give_a_manifest_or_a_real2sim_error(
    tmp_path: Path, nodes: dict[Any, Any], edges: list[Any]
) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(yaml.safe_dump({"nodes": nodes, "edges": edges}), encoding="utf-8")
    read_or_refuse(manifest)


@FUZZ
@given(
    supports=st.dictionaries(
        st.sampled_from(["one.jpg", "a/two.jpg", "../x.jpg", ""]) | st.integers(0, 3),
        st.lists(
            st.fixed_dictionaries(
                {},
                optional={
                    "class": json_values | st.sampled_from(["counter", " ", "dining table"]),
                    "box": json_values
                    | st.lists(st.floats(allow_nan=True) | st.integers(-5, 80), max_size=5),
                },
            ),
            max_size=3,
        )
        | json_values,
        max_size=3,
    )
)
def test_fuzzed_supports_give_a_manifest_or_a_real2sim_error(
    tmp_path: Path, supports: dict[Any, Any]
) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(yaml.safe_dump({"supports": supports}), encoding="utf-8")
    read_or_refuse(manifest)


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("ab:-[]{},&*!|>'\"#\n 0.9e")), max_size=80))
def test_fuzzed_manifest_text_gives_a_manifest_or_a_real2sim_error(
    tmp_path: Path, text: str
) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(text, encoding="utf-8")
    read_or_refuse(manifest)
