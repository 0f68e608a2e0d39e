"""Room inference: the evidence tables, the weak-evidence rule, low-confidence guesses, and the
measurement on real Matterport3D/REVERIE data (no model needed; the model tests are in
test_tag.py)."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path
from typing import Any

import pytest

from real2sim import room_evidence, tag
from real2sim.room_evidence import (
    COCO_ROOM_EVIDENCE,
    EVIDENCE_NAMES,
    OTHER_ROOM_EVIDENCE,
    ROOM_EVIDENCE,
    evidence_class,
)
from real2sim.rooms import ROOMS
from real2sim.tag.nodes import WEAK_CONFIDENCE, WEAK_SHARE, _tag_node

REPO = Path(__file__).resolve().parent.parent


def stats_from(*views: list[tuple[str, float]]) -> dict[str, dict[str, Any]]:
    return tag.node_object_stats([{"class": c, "confidence": p} for c, p in view] for view in views)


def guess_of(*views: list[tuple[str, float]]) -> dict[str, Any]:
    guess = tag.infer_room(stats_from(*views))
    assert guess is not None
    return guess


def tagged_node(views: list[list[tuple[str, float]]], **node: Any) -> dict[str, Any]:
    """A node with ``node``'s attributes, tagged with ``views`` (accept_low among them)."""
    accept_low = node.pop("accept_low", False)
    result: dict[str, Any] = {"id": "n", "room": None, **node}
    detections = [[{"class": c, "confidence": p} for c, p in view] for view in views]
    _tag_node(result, detections, accept_low=accept_low)
    return result


# --------------------------------------------------------------------------- the tables


def test_every_table_row_is_valid() -> None:
    assert len(COCO_ROOM_EVIDENCE) >= 70 and not set(COCO_ROOM_EVIDENCE) & set(OTHER_ROOM_EVIDENCE)
    for name, weights in ROOM_EVIDENCE.items():
        assert name == name.lower() and weights, name
        assert set(weights) <= set(ROOMS), name
        assert all(0 < w <= 1 for w in weights.values()) and sum(weights.values()) <= 1 + 1e-9, name
    # Every room of the paper's table has a class that points to it first.
    tops = {max(weights, key=weights.__getitem__) for weights in ROOM_EVIDENCE.values()}
    assert tops == set(ROOMS)


def test_other_names_count_as_one_class_each() -> None:
    assert set(EVIDENCE_NAMES.values()) <= set(ROOM_EVIDENCE)
    assert not set(EVIDENCE_NAMES) & set(ROOM_EVIDENCE)  # a name never hides a class
    assert all(name == name.lower().strip() and "#" not in name for name in EVIDENCE_NAMES)
    assert evidence_class("Coffee#Table") == "coffee table"
    assert evidence_class("  SOFA ") == "couch"
    assert evidence_class("dining table") == "dining table"
    assert evidence_class("window") is None and evidence_class("person") is None


@pytest.mark.parametrize("name", sorted(ROOM_EVIDENCE))
def test_each_table_row_alone(name: str) -> None:
    """Two clear views of one class: its strongest room is the guess, with its share of the
    class's weights; where two rooms share the top weight, the first in ROOMS, marked a tie."""
    weights = ROOM_EVIDENCE[name]
    guess = guess_of([(name, 0.9)], [(name, 0.8)])
    top = max(weights.values())
    winners = [room for room in ROOMS if weights.get(room) == top]
    assert guess["room"] == winners[0]
    assert guess.get("tied", [winners[0]]) == winners
    assert guess["score"] == round(top * 1.7, 4)
    share = top / sum(weights.values())
    assert guess["confidence"] == round(share * min(1.0, top * 1.7 / tag.MIN_ROOM_EVIDENCE), 4)
    assert guess["low_confidence"] == (len(winners) > 1 or top * 1.7 < tag.MIN_ROOM_EVIDENCE)
    assert guess["evidence"] == [
        {
            "class": name,
            "views": 2,
            "mean_confidence": 0.85,
            "weak": False,
            "weight": top,
            "score": round(top * 1.7, 4),
        }
    ]


# --------------------------------------------------------------------------- the rules


def test_one_weak_toilet_does_not_outweigh_three_chairs() -> None:
    # The user's office chair: three photos of it, and one "toilet" at 0.38 in one of them.
    guess = guess_of([("chair", 0.8), ("toilet", 0.38)], [("chair", 0.7)], [("chair", 0.9)])
    assert guess["room"] == "Office" and not guess["low_confidence"]
    toilet = next(entry for entry in guess["evidence"] if entry["class"] == "toilet")
    assert toilet == {
        "class": "toilet",
        "views": 1,
        "mean_confidence": 0.38,
        "weak": True,
        "weight": 0.0,
        "score": 0.0,
    }
    assert guess["scores"]["Bathroom"] == round(0.38 * WEAK_SHARE, 4)
    # Three chairs in one photo: still Office, but one view is too little to apply.
    guess = guess_of([("chair", 0.7), ("chair", 0.6), ("chair", 0.5), ("toilet", 0.38)])
    assert guess["room"] == "Office" and guess["low_confidence"]
    assert guess["scores"]["Office"] > guess["scores"]["Bathroom"]


def test_a_sink_alone_is_a_tie_named_in_full() -> None:
    guess = guess_of([("sink", 0.9)], [("sink", 0.8)])
    assert guess["tied"] == ["Bathroom", "Kitchen"]
    assert guess["room"] == "Bathroom"  # the tie goes to the first in ROOMS
    assert guess["low_confidence"] and guess["confidence"] == 0.5
    assert guess["reason"] == "a tie: Bathroom, Kitchen have the same evidence"
    node = tagged_node([[("sink", 0.9)], [("sink", 0.8)]])
    assert node["room"] is None and node["room_inferred"] == guess
    # A second object breaks the tie.
    assert guess_of([("sink", 0.9), ("toilet", 0.6)])["room"] == "Bathroom"
    assert guess_of([("sink", 0.9), ("oven", 0.6)])["room"] == "Kitchen"


def test_a_picture_frame_taken_once_for_a_microwave_is_no_kitchen() -> None:
    guess = guess_of([("microwave", 0.3)], [], [("cat", 0.9)])
    assert guess["room"] == "Kitchen" and guess["low_confidence"]
    assert guess["reason"] == f"only weak evidence (mean confidence below {WEAK_CONFIDENCE})"
    assert guess["confidence"] == round(0.3 * WEAK_SHARE / tag.MIN_ROOM_EVIDENCE, 4)
    node = tagged_node([[("microwave", 0.3)], [], [("cat", 0.9)]])
    assert node["room"] is None and "room_source" not in node
    assert node["room_inferred"]["evidence"][0]["weak"] is True
    # Seen clearly, a microwave is a kitchen.
    assert not guess_of([("microwave", 0.8)])["low_confidence"]


def test_weak_evidence_adds_up_but_never_decides_alone() -> None:
    views = [[("toilet", 0.35)]] * 10  # ten shaky views: 3.5 of support, kept at a quarter
    guess = guess_of(*views)
    assert guess["room"] == "Bathroom" and guess["low_confidence"]
    assert guess["score"] == round(3.5 * WEAK_SHARE, 4)
    assert not guess_of([("toilet", 0.3)], [("toilet", 0.5)])["low_confidence"]  # mean 0.4


@pytest.mark.parametrize(
    ("views", "room"),
    [
        # Outdoor: street furniture, animals, traffic.
        ([[("traffic light", 0.7), ("car", 0.8), ("bicycle", 0.6)]], "Outdoor"),
        ([[("bench", 0.8), ("bird", 0.6)], [("bench", 0.7), ("potted plant", 0.5)]], "Outdoor"),
        ([[("stop sign", 0.9)], [("bus", 0.6), ("car", 0.7)]], "Outdoor"),
        # Garage: vehicles with no street around them.
        ([[("car", 0.9)], [("bicycle", 0.7), ("motorcycle", 0.6)]], "Garage"),
        # Gym and Recreation: sports gear.
        ([[("tennis racket", 0.8)], [("tennis racket", 0.7)]], "Gym"),
        ([[("sports ball", 0.8)], [("sports ball", 0.7)]], "Recreation"),
        ([[("pool table", 0.9)]], "Recreation"),
        ([[("exercise machine", 0.8)]], "Gym"),
        # Dining: a table laid with glasses and cutlery, several chairs around it.
        (
            [
                [("dining table", 0.8), ("chair", 0.9), ("chair", 0.8), ("wine glass", 0.6)],
                [("dining table", 0.7), ("chair", 0.7), ("fork", 0.5), ("knife", 0.5)],
            ],
            "Dining",
        ),
        # The rest of the paper's rooms.
        ([[("bed", 0.7)]], "Bedroom"),
        ([[("couch", 0.8), ("tv", 0.6)]], "Lounge"),
        ([[("laptop", 0.8), ("keyboard", 0.6), ("mouse", 0.5)]], "Office"),
        ([[("tv", 0.9), ("keyboard", 0.7)]], "Office"),  # a monitor ("tv") at a desk
        ([[("sink", 0.9)], [("microwave", 0.7), ("refrigerator", 0.5)]], "Kitchen"),
        ([[("toilet", 0.6)]], "Bathroom"),
        ([[("toilet", 0.3)], [("toilet", 0.5)]], "Bathroom"),  # mean 0.4: steady
        ([[("chair", 0.9)], [("chair", 0.9)]], "Office"),  # a chair without a table: a desk's
    ],
)
def test_confident_rooms(views: list[list[tuple[str, float]]], room: str) -> None:
    guess = guess_of(*views)
    assert (guess["room"], guess["low_confidence"]) == (room, False), guess


@pytest.mark.parametrize(
    "views",
    [
        [[("person", 0.9), ("cat", 0.9), ("cell phone", 0.9)]],  # no evidence
        [[("window", 0.9)]],  # not a class of any table
        [],
    ],
)
def test_no_evidence_no_guess(views: list[list[tuple[str, float]]]) -> None:
    assert tag.infer_room(stats_from(*views)) is None
    node = tagged_node(views)
    assert node["room"] is None and "room_inferred" not in node


def test_guess_confidence_is_the_share_of_all_scores() -> None:
    guess = guess_of([("sink", 1.0), ("toilet", 1.0)])
    assert guess["scores"] == {"Bathroom": 1.5, "Kitchen": 0.5}
    assert guess["confidence"] == 0.75  # Bathroom 0.5 + 1.0 of 2.0
    assert [(e["class"], e["weight"], e["score"]) for e in guess["evidence"]] == [
        ("toilet", 1.0, 1.0),
        ("sink", 0.5, 0.5),
    ]


def test_other_names_are_evidence_and_say_what_they_count_as() -> None:
    guess = guess_of([("sofa", 0.9), ("coffee#table", 0.8)])
    assert guess["room"] == "Lounge"
    assert [(e["class"], e.get("counts_as")) for e in guess["evidence"]] == [
        ("sofa", "couch"),
        ("coffee#table", "coffee table"),
    ]


# --------------------------------------------------------------------------- applying a guess


def test_a_low_guess_is_recorded_not_applied_unless_accepted() -> None:
    views = [[("chair", 0.7), ("chair", 0.6), ("toilet", 0.38)]]
    node = tagged_node(views)
    assert node["room"] is None and node["room_inferred"]["room"] == "Office"
    assert node["room_inferred"]["low_confidence"] is True
    accepted = tagged_node(views, accept_low=True)
    assert (accepted["room"], accepted["room_source"]) == ("Office", "inferred")
    assert accepted["room_inferred"] == node["room_inferred"]
    # Tagged again without accept_low, the earlier low guess is taken back.
    again = tagged_node(views, room="Office", room_source="inferred")
    assert (again["room"], again["room_source"]) == (None, None)


@pytest.mark.parametrize("source", ["name", "manifest", None, "confirmed"])
def test_a_given_room_is_never_overridden(source: str | None) -> None:
    node = tagged_node([[("toilet", 0.9)]], room="Kitchen", room_source=source, accept_low=True)
    assert (node["room"], node["room_source"]) == ("Kitchen", source)
    assert node["room_inferred"]["room"] == "Bathroom"  # kept beside it: the disagreement shows


def test_a_confident_guess_is_applied() -> None:
    node = tagged_node([[("bed", 0.9)], [("bed", 0.8), ("tv", 0.5)]])
    assert (node["room"], node["room_source"]) == ("Bedroom", "inferred")
    assert node["objects"] == ["bed", "tv"]
    assert json.loads(json.dumps(node)) == node  # plain JSON, as the graph document holds it


# --------------------------------------------------------------------------- the docs


def documented_rows(page: str, columns: int) -> dict[str, list[str]]:
    """First cell -> the other cells of every table row of ``docs/<page>`` with ``columns``."""
    text = (REPO / "docs" / page).read_text(encoding="utf-8")
    rows = {}
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(cells) == columns:
            rows[cells[0].strip("`")] = cells[1:]
    return rows


def test_the_documented_tables_are_the_tables() -> None:
    rows = documented_rows("rooms.md", 3)
    tables = {
        name: {room: float(w) for room, w in (part.split() for part in cells[0].split(", "))}
        for name, cells in rows.items()
        if name in ROOM_EVIDENCE
    }
    assert tables == ROOM_EVIDENCE
    # Every row says why, in the code's words.
    source = Path(room_evidence.__file__).read_text(encoding="utf-8")
    reasons = dict(re.findall(r"^    ([a-z][a-z ]*): [A-Z][^#]*  # (.+)$", source, flags=re.M))
    assert {name: rows[name][1] for name in ROOM_EVIDENCE} == reasons
    names = {
        name.strip().strip("`"): cls
        for cls, cells in documented_rows("rooms.md", 2).items()
        if cls in ROOM_EVIDENCE
        for name in cells[0].split(", ")
    }
    assert names == EVIDENCE_NAMES
    text = (REPO / "docs" / "rooms.md").read_text(encoding="utf-8")
    assert f"below **{WEAK_CONFIDENCE}**" in text and f"**{WEAK_SHARE}**" in text
    assert f"at least **{tag.MIN_ROOM_EVIDENCE}**" in text


# --------------------------------------------------------------------------- real data


def load_benchmark() -> Any:
    path = REPO / "benchmarks" / "bench_rooms.py"
    spec = importlib.util.spec_from_file_location("bench_rooms", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_rooms"] = module
    spec.loader.exec_module(module)
    return module


def test_on_matterport_the_new_inference_beats_today_and_the_most_frequent_room(
    shared_dir: Path,
) -> None:
    bench = load_benchmark()
    viewpoints = bench.load_viewpoints(shared_dir)
    evaluated, scored = bench.score_all(viewpoints)
    assert len(viewpoints) == 921 and len(evaluated) == 593
    accuracy = {result.name: result.accuracy()[0] / len(evaluated) for result in scored}
    new, confident = accuracy[bench.NEW_GUESS], accuracy[bench.NEW_CONFIDENT]
    today = accuracy[bench.TODAY]
    frequent = next(value for name, value in accuracy.items() if bench.MOST_FREQUENT in name)
    assert new > today + 0.1 and new > frequent + 0.1, accuracy
    assert confident > today and confident > frequent, accuracy
    # The old function, copied, still answers as HEAD did.
    assert bench.old_infer_room(stats_from([("sink", 0.9)], [("sink", 0.9)])) is None
    assert bench.old_infer_room(stats_from([("toilet", 0.38), ("chair", 0.7)])) is None
    assert bench.old_infer_room(stats_from([("toilet", 0.6)])) == "Bathroom"
