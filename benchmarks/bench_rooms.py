"""Benchmark: room inference on real data no one here wrote (Matterport3D + REVERIE).

Each included viewpoint of the 10 paper scans is a node whose objects are the REVERIE object
names annotated within 3 m of it (``mp3d/objects/<scan>.json``), each counted as seen once at
confidence 1.0; its truth is Matterport's own region label (``mp3d/regions/``) mapped onto the
room vocabulary by ``rooms.MP3D_REGION_ROOMS``. Viewpoints whose region maps to no room
(hallways, stairs, closets, ...) are left out and counted. Prints accuracy overall, per room and
per scan, and the confusion table, for the new inference (its best guess, what ``accept_low``
applies, and its confident rooms alone), today's inference (copied below from HEAD before issue
13; fed the names as the new name table maps them onto COCO, and as they are), today's rule
with the new tables, and always answering the most frequent room; then the
time per 1,000 nodes. A node without an answer counts as wrong.

    python benchmarks/bench_rooms.py [--shared ../shared] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim import mp3d, tag
from real2sim.room_evidence import evidence_class, room_scores
from real2sim.rooms import MP3D_REGION_ROOMS, ROOMS

REPO = Path(__file__).resolve().parent.parent

# --------------------------------------------------------------- today's inference (HEAD, b57cf3d)
# Copied from `git show HEAD:real2sim/rooms.py` (COCO_ROOM_EVIDENCE, room_scores) and
# `HEAD:real2sim/tag/nodes.py` (infer_room), so that "old" stays measurable after the change.

OLD_COCO_ROOM_EVIDENCE: dict[str, dict[str, float]] = {
    # Bathroom
    "toilet": {"Bathroom": 1.0},
    "toothbrush": {"Bathroom": 0.9},
    "hair drier": {"Bathroom": 0.6, "Bedroom": 0.4},
    "sink": {"Bathroom": 0.5, "Kitchen": 0.5},
    # Bedroom
    "bed": {"Bedroom": 1.0},
    "teddy bear": {"Bedroom": 0.6, "Recreation": 0.2},
    "suitcase": {"Bedroom": 0.5, "Garage": 0.2},
    "tie": {"Bedroom": 0.5},
    # Kitchen
    "oven": {"Kitchen": 1.0},
    "microwave": {"Kitchen": 1.0},
    "refrigerator": {"Kitchen": 1.0},
    "toaster": {"Kitchen": 1.0},
    "knife": {"Kitchen": 0.6, "Dining": 0.4},
    "fork": {"Dining": 0.5, "Kitchen": 0.5},
    "spoon": {"Dining": 0.5, "Kitchen": 0.5},
    "bowl": {"Kitchen": 0.5, "Dining": 0.5},
    "cup": {"Kitchen": 0.4, "Dining": 0.3, "Office": 0.3},
    "bottle": {"Kitchen": 0.4, "Dining": 0.3, "Office": 0.3},
    "banana": {"Kitchen": 0.6, "Dining": 0.4},
    "apple": {"Kitchen": 0.6, "Dining": 0.4},
    "orange": {"Kitchen": 0.6, "Dining": 0.4},
    "broccoli": {"Kitchen": 0.6, "Dining": 0.4},
    "carrot": {"Kitchen": 0.6, "Dining": 0.4},
    # Dining
    "dining table": {"Dining": 0.8, "Kitchen": 0.2},
    "wine glass": {"Dining": 0.6, "Kitchen": 0.2, "Lounge": 0.2},
    "sandwich": {"Dining": 0.5, "Kitchen": 0.5},
    "hot dog": {"Dining": 0.5, "Kitchen": 0.5},
    "pizza": {"Dining": 0.5, "Kitchen": 0.5},
    "donut": {"Dining": 0.5, "Kitchen": 0.5},
    "cake": {"Dining": 0.5, "Kitchen": 0.5},
    "chair": {"Office": 0.4, "Dining": 0.4, "Lounge": 0.2},
    # Lounge
    "couch": {"Lounge": 1.0},
    "tv": {"Lounge": 0.6, "Office": 0.3, "Bedroom": 0.1},  # YOLO calls computer monitors "tv"
    "remote": {"Lounge": 0.8, "Bedroom": 0.2},
    "potted plant": {"Lounge": 0.5, "Office": 0.3, "Outdoor": 0.2},
    "vase": {"Lounge": 0.5, "Dining": 0.3},
    "clock": {"Kitchen": 0.3, "Lounge": 0.3, "Office": 0.2, "Bedroom": 0.2},
    # Office
    "keyboard": {"Office": 1.0},
    "mouse": {"Office": 1.0},
    "laptop": {"Office": 0.5, "Lounge": 0.25, "Bedroom": 0.25},
    "book": {"Office": 0.5, "Lounge": 0.3, "Bedroom": 0.2},
    "scissors": {"Office": 0.6, "Kitchen": 0.4},
    # Garage
    "car": {"Garage": 1.0},
    "motorcycle": {"Garage": 1.0},
    "bicycle": {"Garage": 0.6, "Outdoor": 0.4},
    "truck": {"Outdoor": 0.6, "Garage": 0.4},
    "skis": {"Garage": 0.6, "Outdoor": 0.4},
    "snowboard": {"Garage": 0.6, "Outdoor": 0.4},
    "surfboard": {"Garage": 0.5, "Outdoor": 0.5},
    "skateboard": {"Outdoor": 0.5, "Garage": 0.5},
    # Outdoor
    "bench": {"Outdoor": 0.7, "Gym": 0.3},
    "traffic light": {"Outdoor": 1.0},
    "fire hydrant": {"Outdoor": 1.0},
    "stop sign": {"Outdoor": 1.0},
    "parking meter": {"Outdoor": 1.0},
    "bus": {"Outdoor": 1.0},
    "train": {"Outdoor": 1.0},
    "airplane": {"Outdoor": 1.0},
    "boat": {"Outdoor": 1.0},
    "bird": {"Outdoor": 0.7},
    "horse": {"Outdoor": 1.0},
    "sheep": {"Outdoor": 1.0},
    "cow": {"Outdoor": 1.0},
    "elephant": {"Outdoor": 1.0},
    "bear": {"Outdoor": 1.0},
    "zebra": {"Outdoor": 1.0},
    "giraffe": {"Outdoor": 1.0},
    "kite": {"Outdoor": 1.0},
    "umbrella": {"Outdoor": 0.6},
    "frisbee": {"Outdoor": 0.6, "Recreation": 0.4},
    # Gym and Recreation (sports gear)
    "sports ball": {"Gym": 0.4, "Recreation": 0.3, "Outdoor": 0.3},
    "tennis racket": {"Gym": 0.5, "Outdoor": 0.3, "Recreation": 0.2},
    "baseball bat": {"Gym": 0.4, "Outdoor": 0.4, "Garage": 0.2},
    "baseball glove": {"Gym": 0.4, "Outdoor": 0.4, "Recreation": 0.2},
}


def old_room_scores(
    support: Mapping[str, float], table: Mapping[str, Mapping[str, float]] = OLD_COCO_ROOM_EVIDENCE
) -> dict[str, float]:
    scores: dict[str, float] = {}
    for name, amount in support.items():
        for room, weight in table.get(name.strip().lower(), {}).items():
            scores[room] = scores.get(room, 0.0) + weight * float(amount)
    return scores


def old_infer_room(
    object_stats: Mapping[str, Mapping[str, Any]],
    scores_of: Callable[[Mapping[str, float]], dict[str, float]] = old_room_scores,
) -> str | None:
    """HEAD's infer_room, cut to the room it returns (its evidence list is not needed here)."""
    support: dict[str, float] = {}
    for name, stats in object_stats.items():
        count = int(stats.get("views", 0))
        mean = float(stats.get("mean_confidence", 1.0))
        if count > 0:
            support[name] = count * mean
    scores = scores_of(support)
    if not scores:
        return None
    ranked = sorted(scores.items(), key=lambda item: (-item[1], ROOMS.index(item[0])))
    room, best = ranked[0]
    if best < 0.5:  # HEAD's MIN_ROOM_EVIDENCE
        return None
    if len(ranked) > 1 and math.isclose(ranked[1][1], best, rel_tol=1e-9, abs_tol=1e-12):
        return None
    return room


def old_stats(object_stats: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """The stats as today's COCO-only table can read them: each name as the COCO class the new
    name table makes of it ("sofa" -> "couch"), others dropped (its best case)."""
    coco: dict[str, Mapping[str, Any]] = {}
    for name, stats in object_stats.items():
        evidence = evidence_class(name)
        if evidence in OLD_COCO_ROOM_EVIDENCE:
            coco[evidence] = stats
    return coco


# --------------------------------------------------------------------------- the data


@dataclass(frozen=True)
class Viewpoint:
    scan: str
    viewpoint: str
    code: str
    truth: str | None
    stats: dict[str, dict[str, Any]]


def seen_once(names: list[str]) -> dict[str, dict[str, Any]]:
    """A node's object_stats when each listed object is seen in one view at confidence 1.0."""
    once = {"views": 1, "detections": 1, "max_confidence": 1.0, "mean_confidence": 1.0}
    return {name: dict(once) for name in names}


def load_viewpoints(shared: Path) -> list[Viewpoint]:
    """Every viewpoint with an object list, with its region code and the room it maps to."""
    data = shared / "data" / "mp3d"
    regions = mp3d.read_regions(sorted((data / "regions").glob("*_panorama_to_region.txt")))
    viewpoints = []
    for path in sorted((data / "objects").glob("*.json")):
        for viewpoint, names in sorted(mp3d.read_object_lists([path]).items()):
            code = regions.get(viewpoint, (None, "-"))[1]
            truth = MP3D_REGION_ROOMS.get(code)
            viewpoints.append(Viewpoint(path.stem, viewpoint, code, truth, seen_once(names)))
    return viewpoints


# --------------------------------------------------------------------------- the methods


def new_guess(stats: Mapping[str, Mapping[str, Any]]) -> str | None:
    guess = tag.infer_room(stats)
    return guess["room"] if guess else None


def new_confident(stats: Mapping[str, Mapping[str, Any]]) -> str | None:
    guess = tag.infer_room(stats)
    return guess["room"] if guess and not guess["low_confidence"] else None


def today(stats: Mapping[str, Mapping[str, Any]]) -> str | None:
    return old_infer_room(old_stats(stats))


def today_raw_names(stats: Mapping[str, Mapping[str, Any]]) -> str | None:
    return old_infer_room(stats)


def today_rule_new_tables(stats: Mapping[str, Mapping[str, Any]]) -> str | None:
    return old_infer_room(stats, scores_of=room_scores)


NEW_GUESS = "new: best guess (--accept-low)"
NEW_CONFIDENT = "new: confident only (default)"
TODAY = "today (HEAD)"
METHODS: dict[str, Callable[[Mapping[str, Mapping[str, Any]]], str | None]] = {
    NEW_GUESS: new_guess,
    NEW_CONFIDENT: new_confident,
    TODAY: today,
    "today (HEAD), raw REVERIE names": today_raw_names,
    "today's rule, new tables": today_rule_new_tables,
}
MOST_FREQUENT = "most frequent room"


@dataclass(frozen=True)
class Scored:
    """One method's answers on the evaluated viewpoints, beside their truths and scans."""

    name: str
    answers: tuple[str | None, ...]
    truths: tuple[str, ...]
    scans: tuple[str, ...]

    def accuracy(self, room: str | None = None, scan: str | None = None) -> tuple[int, int]:
        """(right, total) over the viewpoints of ``room`` and ``scan`` (None: all)."""
        kept = [
            i
            for i in range(len(self.truths))
            if room in (None, self.truths[i]) and scan in (None, self.scans[i])
        ]
        return sum(1 for i in kept if self.answers[i] == self.truths[i]), len(kept)

    def answered(self) -> tuple[int, int]:
        given = [i for i, answer in enumerate(self.answers) if answer is not None]
        return sum(1 for i in given if self.answers[i] == self.truths[i]), len(given)


def score_all(viewpoints: list[Viewpoint]) -> tuple[list[Viewpoint], list[Scored]]:
    """The viewpoints that have a room, and every method's answers on them."""
    evaluated = [v for v in viewpoints if v.truth is not None]
    truths = tuple(str(v.truth) for v in evaluated)
    scans = tuple(v.scan for v in evaluated)
    scored = [
        Scored(name, tuple(method(v.stats) for v in evaluated), truths, scans)
        for name, method in METHODS.items()
    ]
    # The best constant answer, chosen knowing the truth: the bar any inference must clear.
    frequent = Counter(truths).most_common(1)[0][0]
    constant = (frequent,) * len(truths)
    scored.append(Scored(f"{MOST_FREQUENT} ({frequent})", constant, truths, scans))
    return evaluated, scored


# --------------------------------------------------------------------------- printing


def percent(hits: int, total: int) -> str:
    return f"{100.0 * hits / total:.1f}%" if total else "-"


def print_table(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join(" --- " for _ in header) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def print_data(viewpoints: list[Viewpoint], evaluated: list[Viewpoint]) -> None:
    left_out = Counter(v.code for v in viewpoints if v.truth is None)
    empty = sum(1 for v in evaluated if not v.stats)
    print(
        f"{len(viewpoints)} viewpoints with an object list in "
        f"{len({v.scan for v in viewpoints})} scans; {len(evaluated)} evaluated (their region "
        f"maps to a room); {empty} of those have an empty object list (no method but the "
        "constant can answer them)."
    )
    print(
        "Left out, by region code (it maps to no room of the vocabulary): "
        + ", ".join(f"{code} {count}" for code, count in sorted(left_out.items()))
        + f" (total {sum(left_out.values())})."
    )
    print()


def print_accuracy(evaluated: list[Viewpoint], scored: list[Scored]) -> None:
    rooms = [room for room in ROOMS if any(v.truth == room for v in evaluated)]
    counts = Counter(v.truth for v in evaluated)
    header = ["method", f"overall (n={len(evaluated)})", "answered: right/given"]
    header += [f"{room} ({counts[room]})" for room in rooms]
    rows = []
    for result in scored:
        right, given = result.answered()
        row = [result.name, percent(*result.accuracy()), f"{right}/{given} {percent(right, given)}"]
        row += [percent(*result.accuracy(room=room)) for room in rooms]
        rows.append(row)
    print_table(header, rows)


def print_by_scan(evaluated: list[Viewpoint], scored: list[Scored]) -> None:
    scans = sorted({v.scan for v in evaluated})
    header = ["method"] + [f"{scan} ({sum(v.scan == scan for v in evaluated)})" for scan in scans]
    rows = []
    for result in scored:
        rows.append([result.name, *(percent(*result.accuracy(scan=scan)) for scan in scans)])
    print_table(header, rows)


def print_confusion(result: Scored) -> None:
    print(f"Confusion, {result.name} (rows: truth, columns: answer):")
    print()
    rooms = [room for room in ROOMS if room in result.truths or room in result.answers]
    pairs = Counter(zip(result.truths, result.answers, strict=True))
    rows = []
    for truth in rooms:
        if truth not in result.truths:
            continue
        cells = [str(pairs[(truth, answer)] or ".") for answer in [*rooms, None]]
        rows.append([truth, *cells])
    print_table(["truth \\ answer", *rooms, "none"], rows)


def time_per_thousand(evaluated: list[Viewpoint], repeat: int) -> dict[str, float]:
    """Milliseconds per 1,000 nodes, best of ``repeat`` passes over all evaluated nodes."""
    timings = {}
    for name, method in (("new infer_room", tag.infer_room), ("today's infer_room", today)):
        best = math.inf
        for _ in range(repeat):
            start = time.perf_counter()
            for viewpoint in evaluated:
                method(viewpoint.stats)
            best = min(best, time.perf_counter() - start)
        timings[name] = 1000.0 * best / len(evaluated) * 1000.0
    return timings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=REPO.parent / "shared")
    parser.add_argument("--repeat", type=int, default=5)
    args, _ = parser.parse_known_args()  # run_all.py passes every benchmark the same flags
    if not (args.shared / "data" / "mp3d" / "objects").is_dir():
        print(f"needs {args.shared / 'data' / 'mp3d'} (pass --shared)", file=sys.stderr)
        return 1
    viewpoints = load_viewpoints(args.shared)
    evaluated, scored = score_all(viewpoints)
    print_data(viewpoints, evaluated)
    print_accuracy(evaluated, scored)
    print("Accuracy per scan:")
    print()
    print_by_scan(evaluated, scored)
    by_name = {result.name: result for result in scored}
    print_confusion(by_name[NEW_GUESS])
    print_confusion(by_name[TODAY])
    for name, milliseconds in time_per_thousand(evaluated, args.repeat).items():
        print(f"{name}: {milliseconds:.1f} ms per 1,000 nodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
