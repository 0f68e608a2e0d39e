"""``real2sim rooms``: the user's room decisions survive a re-tag and a rebuild, and reach the DOM.

Real photos (the bundled office example, TUM RGB-D frames) and the real int8 YOLOv8n.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from helpers_build import REPO, assert_ok, invoke

from real2sim import documents
from real2sim.errors import InputError
from real2sim.room_choices import apply_choices, parse_room

OFFICE_EXAMPLE = REPO / "examples" / "office_photos"


@pytest.fixture
def office_build(tmp_path: Path, yolo_model: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The bundled office example built (tagged) in a fresh folder; the current folder."""
    for name in ("REAL2SIM_WORKSPACE", "REAL2SIM_MODEL"):
        monkeypatch.delenv(name, raising=False)
    photos = tmp_path / "office_photos"
    shutil.copytree(OFFICE_EXAMPLE, photos)
    monkeypatch.chdir(tmp_path)
    assert_ok(invoke("build", photos, "--model", yolo_model))
    return photos


def _head_nodes(photos: Path) -> dict[str, dict[str, Any]]:
    index = json.loads((photos / ".real2sim" / "workspace.json").read_text())
    head = next(entry for entry in index["revisions"] if entry["id"] == index["head"])
    document = documents.read_document(photos / ".real2sim" / head["file"], "scene-graph")
    return {node["id"]: node for node in document["graph"]["nodes"]}


def _newest_dom(photos: Path) -> dict[str, Any]:
    index = json.loads((photos / ".real2sim" / "workspace.json").read_text())
    return documents.read_document(photos / ".real2sim" / index["doms"][-1]["file"], "dom")


def test_rooms_lists_every_node_with_its_guess_and_evidence(office_build: Path) -> None:
    result = invoke("rooms", "--json")
    assert_ok(result)
    rows = {row["node"]: row for row in json.loads(result.stdout)["nodes"]}
    assert set(rows) == {"desk_front", "desk_corner", "desk_side"}
    for row in rows.values():
        assert row["room"] == "Office" and row["source"] == "inferred"
        assert row["guess"] == "Office" and row["confidence"] > 0
        assert any(item["class"] == "chair" for item in row["evidence"])


def test_a_decision_survives_a_retag_and_a_rebuild(office_build: Path, yolo_model: Path) -> None:
    assert_ok(invoke("rooms", "set", "desk_side", "kitchen"))
    assert_ok(invoke("rooms", "set", "desk_corner", "none"))
    nodes = _head_nodes(office_build)
    assert nodes["desk_side"]["room"] == "Kitchen"
    assert nodes["desk_side"]["room_source"] == "confirmed"
    assert nodes["desk_side"]["room_inferred"]["room"] == "Office"  # the guess stays visible
    assert nodes["desk_corner"]["room"] is None

    assert_ok(invoke("tag", "--model", yolo_model, "--force"))
    nodes = _head_nodes(office_build)
    assert nodes["desk_side"]["room"] == "Kitchen" and nodes["desk_corner"]["room"] is None

    assert_ok(invoke("build", office_build, "--model", yolo_model, "--force"))
    nodes = _head_nodes(office_build)
    assert (nodes["desk_side"]["room"], nodes["desk_side"]["room_source"]) == (
        "Kitchen",
        "confirmed",
    )
    assert nodes["desk_corner"]["room"] is None
    assert nodes["desk_front"]["room"] == "Office"  # undecided: tagging's guess, as before
    # The DOM build made places Kitchen objects (bowl, salt and pepper) at the kitchen node.
    dom = _newest_dom(office_build)
    placed = {entry["name"] for entry in dom["objects"]}
    assert "bowl" in placed


def test_accept_confirms_the_guesses_and_unset_forgets(office_build: Path) -> None:
    result = invoke("rooms", "accept")
    assert_ok(result)
    assert "accepted 3" in result.stderr
    nodes = _head_nodes(office_build)
    assert {node["room_source"] for node in nodes.values()} == {"confirmed"}
    assert_ok(invoke("rooms", "unset", "desk_front"))
    choices = documents.read_document(office_build / ".real2sim" / "rooms.json", "room-choices")
    assert set(choices["choices"]) == {"desk_corner", "desk_side"}


def test_bad_room_and_node_are_one_line_errors(office_build: Path) -> None:
    before = (office_build / ".real2sim" / "workspace.json").read_bytes()
    for args, words in (
        (("rooms", "set", "desk_side", "banana"), "not a room"),
        (("rooms", "set", "hall", "Kitchen"), "not a node of the head revision"),
        (("rooms", "unset", "desk_side"), "no room decision"),
    ):
        result = invoke(*args)
        assert result.exit_code == 1, result.output
        assert words in result.stderr and "internal error" not in result.stderr
    assert (office_build / ".real2sim" / "workspace.json").read_bytes() == before


def test_room_words_and_choices_for_missing_nodes() -> None:
    assert parse_room("living room") == "Lounge"
    assert parse_room("KITCHEN") == "Kitchen"
    assert parse_room("none") is None
    with pytest.raises(InputError, match="not a room"):
        parse_room("banana")
    graph = {"nodes": [{"id": "a", "room": None}]}
    warnings = apply_choices(graph, {"a": "Office", "gone": "Kitchen"})
    assert graph["nodes"][0] == {"id": "a", "room": "Office", "room_source": "confirmed"}
    assert len(warnings) == 1 and "gone" in warnings[0]


def test_a_capture_without_any_room_still_gets_a_dom(
    tmp_path: Path, yolo_model: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Folder names that name no room, photos of noise (nothing room-like for YOLO to see).
    from helpers_build import make_jpeg

    photos = tmp_path / "square"
    for index in range(6):
        make_jpeg(photos / f"spot_{index % 3}" / f"img_{index}.jpg", seed=index)
    monkeypatch.chdir(tmp_path)
    result = invoke("build", photos, "--model", yolo_model, "-T", "5", "-E", "2", "--json")
    assert_ok(result)
    assert "so they may go to any of the 3 nodes" in " ".join(result.stderr.split())
    dom = _newest_dom(photos)
    assert dom["params"]["room_fallback"]["nodes"] == "any"
    assert len(dom["objects"]) == 21
    refused = invoke("domify", "--require-rooms", "-T", "5", "-E", "2")
    assert refused.exit_code == 1 and "no object can be placed" in refused.stderr
