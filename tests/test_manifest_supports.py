"""Supports marked in the capture manifest: read and checked with the manifest, carried into the
capture and the scene graph's image entries (``source: "manifest"``), kept by re-tags, never
detections, and used by composite like a detected support of their class, tagged or not.

Captures are copies of the bundled (drawn) lab in tmp_path, where the detector finds no support.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers_build import WORKSPACE, assert_ok, build_json, copy_lab, index_of, invoke, stage
from PIL import Image, ImageDraw

from real2sim import documents, ingest
from real2sim.tag.model import SHIPPED_MODEL

# What examples/make_lab_photos.py drew and marked in the lab's capture.yaml.
BATHROOM_SINK = {"class": "sink", "box": [69.0, 140.0, 170.0, 231.0], "source": "manifest"}
IMAGE_KEYS = {"path", "sha256", "working_copy", "width", "height", "scale"}


def without_supports(photos: Path) -> Path:
    """The capture with its manifest's ``supports`` section (the end of the file) cut off."""
    manifest = photos / "capture.yaml"
    manifest.write_text(manifest.read_text().split("\nsupports:")[0] + "\n", encoding="utf-8")
    return photos


def revision(workspace: Path, index: int = -1) -> dict[str, Any]:
    """A scene-graph revision of the workspace (by default its newest)."""
    entry = index_of(workspace)["revisions"][index]
    return documents.read_document(workspace / entry["file"], expected="scene-graph")


def image_entries(graph: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The real (not synthetic) image entries of a scene graph, by path."""
    return {
        entry["path"]: entry
        for node in graph["graph"]["nodes"]
        for entry in node["images"]
        if not entry.get("synthetic")
    }


def mug_cutout(path: Path) -> Path:
    """A chunky RGBA mug (body and handle), transparent around it."""
    image = Image.new("RGBA", (120, 120), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    draw.rectangle([20, 20, 85, 110], fill=(200, 40, 40, 255))
    draw.ellipse([70, 40, 110, 85], outline=(200, 40, 40, 255), width=10)
    image.save(path)
    return path


def test_the_manifest_reader_gives_the_supports(tmp_path: Path) -> None:
    manifest = tmp_path / "capture.yaml"
    manifest.write_text(
        "supports:\n"
        "  a/one.jpg:\n"
        "    - {class: ' counter ', box: [0, 10, 20.5, 30]}\n"
        "    - {class: shelf, box: [1, 2, 3, 4]}\n"
        "  2: []\n",
        encoding="utf-8",
    )
    read = ingest.read_manifest(manifest)
    assert read["supports"] == {
        "a/one.jpg": [
            {"class": "counter", "box": [0.0, 10.0, 20.5, 30.0]},
            {"class": "shelf", "box": [1.0, 2.0, 3.0, 4.0]},
        ],
        "2": [],
    }
    manifest.write_text("nodes: {a: {room: Office}}\n", encoding="utf-8")
    assert "supports" not in ingest.read_manifest(manifest)


def test_the_capture_and_the_graph_carry_the_marked_supports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos")
    workspace = photos / WORKSPACE
    capture = documents.read_document(workspace / "capture.json", expected="capture")
    assert len(capture["supports"]) == 12  # every view but the corridor's
    assert capture["supports"]["bathroom/view_1.jpg"] == [BATHROOM_SINK]
    assert list(capture["supports"]) == sorted(capture["supports"])
    entries = image_entries(revision(workspace))
    assert entries["bathroom/view_1.jpg"]["supports"] == [BATHROOM_SINK]
    assert entries["kitchenette/view_1.jpg"]["supports"][0]["class"] == "counter"
    assert set(entries["corridor/view_1.jpg"]) == IMAGE_KEYS  # nothing marked there

    # A box moved in the manifest: ingest runs again and the new graph has the new box.
    manifest = photos / "capture.yaml"
    manifest.write_text(
        manifest.read_text().replace("[69, 140, 170, 231]", "[70, 141, 170, 231]"),
        encoding="utf-8",
    )
    again = build_json("lab_photos")
    assert stage(again, "ingest")["status"] == "done"
    moved = image_entries(revision(workspace))["bathroom/view_1.jpg"]["supports"]
    assert moved == [{**BATHROOM_SINK, "box": [70.0, 141.0, 170.0, 231.0]}]


def test_a_manifest_outside_the_folder_names_photos_relative_to_itself(tmp_path: Path) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    outside = tmp_path / "capture.yaml"
    outside.write_text(
        (photos / "capture.yaml").read_text().split("\nsupports:")[0]
        + "\nsupports:\n  lab_photos/bathroom/view_1.jpg:\n"
        + "    - {class: sink, box: [69, 140, 170, 231]}\n",
        encoding="utf-8",
    )
    (photos / "capture.yaml").unlink()
    assert_ok(invoke("ingest", photos, "--manifest", outside))
    capture = documents.read_document(photos / WORKSPACE / "capture.json", expected="capture")
    assert capture["supports"] == {"bathroom/view_1.jpg": [BATHROOM_SINK]}


def test_a_manifest_without_supports_gives_the_documents_it_gave_before(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = without_supports(copy_lab(tmp_path / "lab_photos"))
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos")
    workspace = photos / WORKSPACE
    capture = documents.read_document(workspace / "capture.json", expected="capture")
    assert "supports" not in capture
    assert all(set(entry) == IMAGE_KEYS for entry in image_entries(revision(workspace)).values())
    graph_file = workspace / index_of(workspace)["revisions"][-1]["file"]
    assert b"supports" not in graph_file.read_bytes()


def test_a_rejected_or_removed_photo_keeps_no_supports_and_says_so(tmp_path: Path) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    (photos / "sofa" / "view_2.jpg").write_bytes(b"not a photo")
    (photos / "kitchenette" / "view_2.jpg").unlink()
    result = invoke("ingest", photos)
    assert_ok(result)
    text = " ".join(result.stderr.split())
    assert "field 'supports.sofa/view_2.jpg': 'sofa/view_2.jpg' was rejected (not an image)" in text
    assert "field 'supports.kitchenette/view_2.jpg': 'kitchenette/view_2.jpg': no such" in text
    capture = documents.read_document(photos / WORKSPACE / "capture.json", expected="capture")
    kept = set(capture["supports"])
    assert "sofa/view_1.jpg" in kept and not {"sofa/view_2.jpg", "kitchenette/view_2.jpg"} & kept


def test_an_untagged_graph_composites_on_the_marked_supports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The mug goes on the desks, tables and counter the lab marks, each used like a detection
    of its class: base in its surface band, whole width inside its box, confidence 1, and the
    record says it came from the manifest."""
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos")
    cutout = mug_cutout(tmp_path / "mug.png")
    result = invoke("composite", "--object", "mug", "--cutout", cutout, "--json")
    assert_ok(result)
    (record_file,) = (photos / WORKSPACE / "composites" / "mug").glob("*/composites.json")
    record = json.loads(record_file.read_text(encoding="utf-8"))
    made = record["composites"]
    # The corridor has nothing marked, the sofa only its couch, where no mug goes.
    skipped = {(entry["node"], entry["reason"]) for entry in record["skipped"]}
    assert skipped == {("corridor", "no support"), ("sofa", "no support")}
    assert {composite["node"] for composite in made} == {
        "kitchenette", "meeting_table", "office_desk", "office_printer"
    }  # fmt: skip
    marked = image_entries(revision(photos / WORKSPACE, -2))
    for composite in made:
        support = composite["placement"]["support"]
        assert support["kind"] == "detection" and support["source"] == "manifest"
        assert support["confidence"] == 1.0 and composite["view"]["detections"] == 0
        view = marked[composite["view"]["path"]]
        mark = {"class": support["class"], "box": support["box"], "source": "manifest"}
        assert mark in view["supports"]
        x1, _, x2, y2 = composite["placement"]["pasted_box"]
        assert support["band"][0] <= y2 <= support["band"][1] + 1
        assert support["box"][0] <= x1 and x2 <= support["box"][2]


def test_marked_supports_survive_a_re_tag_and_are_never_detections(tmp_path: Path) -> None:
    """Tagged with the shipped model: the graph's image entries keep the marks, and no room,
    node object or detection comes from them (the detector sees no desk, counter or sink in
    the drawings: only a "frisbee", the bathroom's mirror)."""
    photos = copy_lab(tmp_path / "lab_photos")
    summary = build_json(photos, "--model", SHIPPED_MODEL)
    assert stage(summary, "tag")["status"] == "done"
    workspace = photos / WORKSPACE
    tagged = revision(workspace)
    assert image_entries(tagged)["bathroom/view_1.jpg"]["supports"] == [BATHROOM_SINK]
    marked = {"desk", "table", "counter", "shelf", "couch", "sink"}
    for node in tagged["graph"]["nodes"]:
        assert not marked & set(node.get("objects", [])), node["id"]
        assert not marked & set(node.get("object_stats", {})), node["id"]
    (detections,) = (workspace / "detections").glob("*.json")
    found = {
        d["class"]
        for record in json.loads(detections.read_text(encoding="utf-8"))["images"]
        for d in record["detections"]
    }
    assert not marked & found
    for node in tagged["graph"]["nodes"]:  # a counter or a sink would be room evidence
        evidence = (node.get("room_inferred") or {}).get("evidence", [])
        assert not marked & {entry["class"] for entry in evidence}, node["id"]

    # Re-tagged from scratch: the marks are still there.
    assert_ok(invoke("tag", "--workspace", workspace, "--model", SHIPPED_MODEL, "--force"))
    assert image_entries(revision(workspace))["bathroom/view_1.jpg"]["supports"] == [BATHROOM_SINK]


def test_a_marked_support_is_an_obstacle_to_an_object_on_another_one() -> None:
    """Like a detection: a paste on the marked table never covers the marked shelf."""
    from real2sim.composite.placement import Support, obstacles
    from real2sim.composite.views import View, marked_supports

    entry = {
        "path": "a.jpg",
        "supports": [
            {"class": "table", "box": [0, 200, 300, 300], "source": "manifest"},
            {"class": "shelf", "box": [400, 50, 600, 150], "source": "manifest"},
        ],
    }
    view = View("a", entry, "a.jpg", "", 640, 480, [], marked=marked_supports(entry))
    table, shelf = view.marked
    assert table["confidence"] == 1.0 and table["source"] == "manifest"
    blocked = obstacles(view, (480, 640), Support("detection", detection=table), [])
    assert np.allclose(blocked, [shelf["box"]])
