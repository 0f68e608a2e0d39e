"""Attribute tagging: the real int8 TFLite YOLO model on the real TUM office frames.

The frames are ingested (real2sim.ingest) into four node folders; the model runs once for the
module (``tagged``) and the other tests reuse its cache, so only the tests that need new
detections (classes filter, one worker, downscaled copies, a new photo) run the model again.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

import cv2
import pytest

from real2sim import documents, ingest, tag
from real2sim.errors import DocumentError, InputError
from real2sim.room_evidence import COCO_ROOM_EVIDENCE, ROOM_EVIDENCE
from real2sim.tag import detector
from real2sim.tag.nodes import WEAK_CONFIDENCE, WEAK_SHARE

# desk_0: frames 0-4, desk_1: 5-8, desk_2: 9-12, desk_3: 13-16 (the teddy bear's corner).
SPLIT = {
    "desk_0": range(0, 5),
    "desk_1": range(5, 9),
    "desk_2": range(9, 13),
    "desk_3": range(13, 17),
}


def ingest_frames(
    tum_dir: Path, root: Path, split: dict[str, range] = SPLIT, max_size: int = 1600
) -> tuple[dict[str, Any], Path]:
    """The frames copied into one folder per node and ingested: (scene graph, images dir)."""
    frames = sorted(tum_dir.glob("*.png"))
    photos = root / "photos"
    for node, indices in split.items():
        (photos / node).mkdir(parents=True)
        for index in indices:
            shutil.copyfile(frames[index], photos / node / frames[index].name)
    images_dir = root / "images"
    capture = ingest.run(
        ingest.IngestConfig(photos=photos, working_dir=images_dir, max_size=max_size)
    ).document
    graph = documents.new_document("scene-graph", params={}, graph=ingest.scene_graph_data(capture))
    return graph, images_dir


@pytest.fixture(scope="module")
def office(tum_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("office")
    graph, images_dir = ingest_frames(tum_dir, root)
    return {"root": root, "graph": graph, "images": images_dir, "cache": root / "cache"}


@pytest.fixture(scope="module")
def config(yolo_model: Path) -> tag.TagConfig:
    return tag.TagConfig(model=str(yolo_model))


@pytest.fixture(scope="module")
def tagged(office: dict[str, Any], config: tag.TagConfig) -> dict[str, Any]:
    """The first run: every frame through the model, previews written, progress recorded."""
    calls: list[tuple[int, int]] = []
    result = tag.run(
        config,
        office["graph"],
        office["images"],
        office["cache"],
        previews_dir=office["root"] / "previews",
        progress=lambda done, total: calls.append((done, total)),
    )
    return {"result": result, "progress": calls}


def nodes_of(document: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {node["id"]: node for node in document["graph"]["nodes"]}


def classes_seen(detections: dict[str, Any]) -> set[str]:
    return {d["class"] for image in detections["images"] for d in image["detections"]}


# --------------------------------------------------------------------------- what is found


def test_the_office_objects_are_found(tagged: dict[str, Any]) -> None:
    result: tag.TagResult = tagged["result"]
    assert result.tagged == 17 and result.cached == 0
    assert result.warnings == ()
    assert {"chair", "book", "bottle", "cup", "teddy bear"} <= classes_seen(result.detections)
    assert tagged["progress"][0] == (0, 17) and tagged["progress"][-1] == (17, 17)
    assert [done for done, _ in tagged["progress"]] == list(range(18))


def test_per_image_records(tagged: dict[str, Any], yolo_model: Path, config: tag.TagConfig) -> None:
    detections = tagged["result"].detections
    documents.validate_document(detections)
    assert detections["format"] == "real2sim/detections"
    assert detections["model"] == {
        "name": "yolov8n_int8.tflite",
        "sha256": documents.sha256_file(yolo_model),
        "format": "tflite",
    }
    assert detections["params"] == {
        "model": "yolov8n_int8.tflite",
        "model_sha256": documents.sha256_file(yolo_model),
        "imgsz": 640,
        "conf": 0.25,
        "iou": 0.7,
        "classes": None,
    }
    assert {"path": str(yolo_model), "sha256": detections["model"]["sha256"], "kind": "model"} in (
        detections["inputs"]
    )
    assert [image["node"] for image in detections["images"]] == [
        node for node, indices in SPLIT.items() for _ in indices
    ]
    for image in detections["images"]:
        assert (image["width"], image["height"]) == (640, 480)
        confidences = [d["confidence"] for d in image["detections"]]
        assert confidences == sorted(confidences, reverse=True)
        for d in image["detections"]:
            assert config.conf <= d["confidence"] <= 1
            x1, y1, x2, y2 = d["box"]
            assert 0 <= x1 < x2 <= 640 and 0 <= y1 < y2 <= 480
            expected = [x1 / 640, y1 / 480, x2 / 640, y2 / 480]
            assert all(
                math.isclose(a, b, abs_tol=2e-5)
                for a, b in zip(d["box_normalised"], expected, strict=True)
            )
            assert round(d["confidence"], 4) == d["confidence"]
            assert all(round(v, 2) == v for v in d["box"])


def test_node_attributes_agree_with_the_detections(tagged: dict[str, Any]) -> None:
    result: tag.TagResult = tagged["result"]
    documents.validate_document(result.graph_document)
    nodes = nodes_of(result.graph_document)
    assert list(nodes) == list(SPLIT)
    for node_id, node in nodes.items():
        images = [i for i in result.detections["images"] if i["node"] == node_id]
        assert len(images) == len(SPLIT[node_id])
        seen = [{d["class"] for d in image["detections"]} for image in images]
        assert node["objects"] == sorted(set().union(*seen))
        assert list(node["object_stats"]) == node["objects"]
        for name, stats in node["object_stats"].items():
            best = [
                max(d["confidence"] for d in i["detections"] if d["class"] == name)
                for i in images
                if name in {d["class"] for d in i["detections"]}
            ]
            assert stats["views"] == len(best) == sum(name in classes for classes in seen)
            assert stats["detections"] == sum(
                d["class"] == name for i in images for d in i["detections"]
            )
            assert stats["max_confidence"] == max(best)
            assert math.isclose(stats["mean_confidence"], sum(best) / len(best), abs_tol=1e-4)
    assert nodes["desk_0"]["object_stats"]["chair"]["views"] == 5
    assert "teddy bear" in nodes["desk_3"]["objects"]


def test_a_rerun_tags_nothing_loads_no_model_and_gives_the_same_bytes(
    tagged: dict[str, Any],
    office: dict[str, Any],
    config: tag.TagConfig,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_loading(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the model was loaded although every image is cached")

    monkeypatch.setattr(detector, "_Detector", no_loading)
    start = time.perf_counter()
    again = tag.run(config, office["graph"], office["images"], office["cache"])
    assert time.perf_counter() - start < 2.0
    first: tag.TagResult = tagged["result"]
    assert (again.tagged, again.cached) == (0, 17)
    assert documents.dumps(again.detections) == documents.dumps(first.detections)
    assert documents.dumps(again.graph_document) == documents.dumps(first.graph_document)


def test_without_the_cache_every_image_is_tagged_again_with_the_same_result(
    tagged: dict[str, Any], office: dict[str, Any], config: tag.TagConfig
) -> None:
    # What `tag --force` does (issue 12: it used to answer every image from the cache).
    again = tag.run(config, office["graph"], office["images"], office["cache"], use_cache=False)
    first: tag.TagResult = tagged["result"]
    assert (again.tagged, again.cached) == (17, 0)
    assert documents.dumps(again.detections) == documents.dumps(first.detections)


def test_one_worker_gives_the_same_documents(
    tagged: dict[str, Any], office: dict[str, Any], yolo_model: Path, tmp_path: Path
) -> None:
    one = tag.run(
        tag.TagConfig(model=str(yolo_model), workers=1), office["graph"], office["images"], tmp_path
    )
    assert one.tagged == 17
    assert documents.dumps(one.detections) == documents.dumps(tagged["result"].detections)
    assert documents.dumps(one.graph_document) == documents.dumps(tagged["result"].graph_document)


def test_a_new_photo_tags_only_that_photo(
    tagged: dict[str, Any], office: dict[str, Any], config: tag.TagConfig, tmp_path: Path
) -> None:
    images_dir = tmp_path / "images"
    shutil.copytree(office["images"], images_dir)
    frame = cv2.imread(
        str(images_dir / office["graph"]["graph"]["nodes"][0]["images"][0]["working_copy"])
    )
    mirrored = images_dir / "new" / "mirrored.png"
    mirrored.parent.mkdir()
    cv2.imwrite(str(mirrored), frame[:, ::-1])
    graph = json.loads(json.dumps(office["graph"]))
    graph["graph"]["nodes"].append(
        {
            "id": "mirror",
            "room": None,
            "images": [
                {
                    "path": "mirror/mirrored.png",
                    "sha256": documents.sha256_file(mirrored),
                    "working_copy": "new/mirrored.png",
                    "width": 640,
                    "height": 480,
                    "scale": 1.0,
                }
            ],
        }
    )
    graph["graph"]["edges"].append({"source": "desk_3", "target": "mirror", "distance": 1.0})
    cache = tmp_path / "cache"
    shutil.copytree(office["cache"], cache)
    result = tag.run(config, graph, images_dir, cache)
    assert (result.tagged, result.cached) == (1, 17)
    assert "chair" in nodes_of(result.graph_document)["mirror"]["objects"]
    # The mirrored chair boxes are the original ones reflected (within a few pixels).
    original = tagged["result"].detections["images"][0]["detections"]
    mirrored_chairs = [
        d["box"] for d in result.detections["images"][-1]["detections"] if d["class"] == "chair"
    ]
    for box in (d["box"] for d in original if d["class"] == "chair"):
        reflected = [640 - box[2], box[1], 640 - box[0], box[3]]
        assert max(iou(reflected, other) for other in mirrored_chairs) > 0.8


def iou(a: list[float], b: list[float]) -> float:
    width = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    height = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = width * height
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union else 0.0


def test_boxes_of_downscaled_working_copies_are_in_original_pixels(
    tum_dir: Path, tmp_path: Path, config: tag.TagConfig, tagged: dict[str, Any]
) -> None:
    graph, images_dir = ingest_frames(tum_dir, tmp_path, {"desk_0": range(0, 3)}, max_size=320)
    entries = graph["graph"]["nodes"][0]["images"]
    assert [(e["width"], e["height"], e["scale"]) for e in entries] == [(640, 480, 0.5)] * 3
    small = tag.run(config, graph, images_dir, tmp_path / "cache")
    assert small.tagged == 3
    full = tagged["result"].detections["images"][:3]
    for half, whole in zip(small.detections["images"], full, strict=True):
        assert (half["width"], half["height"]) == (640, 480)
        assert (half["working_width"], half["working_height"]) == (320, 240)
        assert half["sha256"] == whole["sha256"]
        # The best chair box from the 320x240 copy lands on the 640x480 run's chair box.
        chair = next(d["box"] for d in half["detections"] if d["class"] == "chair")
        assert max(iou(chair, d["box"]) for d in whole["detections"] if d["class"] == "chair") > 0.7


# --------------------------------------------------------------------------- options


def test_classes_filter(office: dict[str, Any], yolo_model: Path, tmp_path: Path) -> None:
    config = tag.TagConfig(model=str(yolo_model), classes=("chair", "Cup"))
    result = tag.run(config, office["graph"], office["images"], tmp_path)
    assert result.tagged == 17
    assert result.detections["params"]["classes"] == ["chair", "cup"]
    assert classes_seen(result.detections) == {"chair", "cup"}
    for node in nodes_of(result.graph_document).values():
        assert set(node["objects"]) <= {"chair", "cup"}


def test_an_unknown_class_is_refused_with_the_nearest_names(
    office: dict[str, Any], yolo_model: Path, tmp_path: Path
) -> None:
    config = tag.TagConfig(model=str(yolo_model), classes=("chiar",))
    with pytest.raises(InputError) as error:
        tag.run(config, office["graph"], office["images"], tmp_path)
    message = str(error.value)
    assert "--classes: 'chiar' is not a class of model yolov8n_int8.tflite" in message
    assert "did you mean 'chair'" in message and "teddy bear" in message


@pytest.mark.parametrize(
    ("options", "flag"),
    [
        ({"conf": 1.5}, "--conf"),
        ({"iou": -0.1}, "--iou"),
        ({"imgsz": 0}, "--imgsz"),
        ({"batch": 0}, "--batch"),
        ({"classes": ()}, "--classes"),
    ],
)
def test_bad_options_are_refused(
    office: dict[str, Any], yolo_model: Path, tmp_path: Path, options: dict[str, Any], flag: str
) -> None:
    with pytest.raises(InputError, match=flag):
        tag.run(
            tag.TagConfig(model=str(yolo_model), **options),
            office["graph"],
            office["images"],
            tmp_path,
        )


def test_previews_are_written(tagged: dict[str, Any], office: dict[str, Any]) -> None:
    previews = tagged["result"].previews
    assert len(previews) == 17
    for path, record in zip(previews, tagged["result"].detections["images"], strict=True):
        assert path == office["root"] / "previews" / tag.preview_name(record)
        assert path.parent.name == record["node"]
        pixels = cv2.imread(str(path))
        assert pixels is not None and pixels.shape == (480, 640, 3)
    # Boxes are drawn: the preview differs from the working copy.
    record = tagged["result"].detections["images"][0]
    working = cv2.imread(str(office["images"] / record["working_copy"]))
    assert (cv2.absdiff(cv2.imread(str(previews[0])), working) > 60).sum() > 1000


def test_the_contact_sheet_of_a_node(
    tagged: dict[str, Any], office: dict[str, Any], tmp_path: Path
) -> None:
    detections = tagged["result"].detections
    sheet = tag.draw_node_views(detections, office["images"], "desk_0", tmp_path / "desk_0.png")
    pixels = cv2.imread(str(sheet))
    # Five 480-pixel tiles, three to a row, with 8-pixel gaps: 3 columns, 2 rows.
    assert pixels.shape[1] == 3 * 480 + 4 * 8
    assert pixels.shape[0] == 40 + 2 * (360 + 28) + 3 * 8
    with pytest.raises(InputError, match=r"node 'hall' has no tagged images.*desk_0, desk_1"):
        tag.draw_node_views(detections, office["images"], "hall", tmp_path / "hall.png")


def test_missing_working_copies(
    office: dict[str, Any], config: tag.TagConfig, tmp_path: Path
) -> None:
    images_dir = tmp_path / "images"
    shutil.copytree(office["images"], images_dir)
    gone = office["graph"]["graph"]["nodes"][1]["images"][0]
    (images_dir / gone["working_copy"]).unlink()
    result = tag.run(config, office["graph"], images_dir, office["cache"])
    assert (result.tagged, result.cached) == (0, 16)
    assert len(result.warnings) == 1 and gone["path"] in result.warnings[0]
    assert "Run 'real2sim ingest' again" in result.warnings[0]
    with pytest.raises(InputError, match="none of the 17 images of the graph has its working copy"):
        tag.run(config, office["graph"], tmp_path / "nowhere", office["cache"])


def test_a_damaged_cache_entry_is_tagged_again(
    office: dict[str, Any], config: tag.TagConfig, tagged: dict[str, Any], tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    shutil.copytree(office["cache"], cache)
    entry = sorted(p for p in cache.glob("??/*.json"))[0]
    entry.write_text(entry.read_text()[:40])
    result = tag.run(config, office["graph"], office["images"], cache)
    assert (result.tagged, result.cached) == (1, 16)
    assert documents.dumps(result.detections) == documents.dumps(tagged["result"].detections)


def test_the_documents_round_trip_and_the_schema_holds(
    tagged: dict[str, Any], tmp_path: Path
) -> None:
    detections = tagged["result"].detections
    path = documents.write_document(detections, tmp_path / "office.detections.json")
    assert documents.read_document(path, expected="detections") == detections
    broken = json.loads(json.dumps(detections))
    broken["images"][0]["detections"][0]["confidence"] = 2.0
    with pytest.raises(DocumentError, match=r"images\[0\]\.detections\[0\]\.confidence"):
        documents.validate_document(broken)


# --------------------------------------------------------------------------- the model


def test_a_missing_model_path_says_how_to_fix_it(office: dict[str, Any], tmp_path: Path) -> None:
    missing = tmp_path / "models" / "yolov8n.onnx"
    with pytest.raises(tag.ModelUnavailable) as error:
        tag.run(tag.TagConfig(model=str(missing)), office["graph"], office["images"], tmp_path)
    message = str(error.value)
    assert str(missing) in message and "no such file or folder" in message
    assert "--model" in message and "REAL2SIM_MODEL" in message


def test_a_bare_name_without_weights_or_network(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # YOLO_OFFLINE is ultralytics' own switch for "no network"; with it the test does not
    # depend on what the machine can reach.
    monkeypatch.setenv("YOLO_OFFLINE", "1")
    monkeypatch.chdir(tmp_path)
    assert not tag.network_available()
    start = time.perf_counter()
    with pytest.raises(tag.ModelUnavailable) as error:
        tag.resolve_model("yolov8x_not_here.pt")
    assert time.perf_counter() - start < 10
    message = str(error.value)
    assert "no local weights for model 'yolov8x_not_here.pt' (from --model)" in message
    assert "no network to download it" in message
    assert "--model" in message and "REAL2SIM_MODEL" in message


def test_the_model_comes_from_the_option_then_the_environment_then_the_default(
    yolo_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("YOLO_OFFLINE", "1")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(tag.MODEL_ENVIRONMENT_VARIABLE, str(yolo_model))
    assert tag.resolve_model(None) == str(yolo_model)
    local = tmp_path / "mine.tflite"
    shutil.copyfile(yolo_model, local)
    assert tag.resolve_model("mine.tflite") == "mine.tflite"  # --model wins, found in the cwd
    monkeypatch.setenv(tag.MODEL_ENVIRONMENT_VARIABLE, "gone/model.pt")
    with pytest.raises(tag.ModelUnavailable, match=r"from \$REAL2SIM_MODEL"):
        tag.resolve_model(None)
    monkeypatch.delenv(tag.MODEL_ENVIRONMENT_VARIABLE)
    # No yolov8n.pt here and no network: the model shipped in the package (issue 13), unless
    # ultralytics' own weights folder has yolov8n.pt.
    assert Path(tag.resolve_model(None)).name in (tag.SHIPPED_MODEL.name, "yolov8n.pt")
    monkeypatch.setenv(tag.MODEL_ENVIRONMENT_VARIABLE, "none")
    with pytest.raises(tag.ModelUnavailable, match=r"no detector"):
        tag.resolve_model(None)


def test_model_identity_of_files_and_folders(yolo_model: Path, tmp_path: Path) -> None:
    assert tag.model_sha256(yolo_model) == documents.sha256_file(yolo_model)
    assert tag.model_sha256(yolo_model, tmp_path) == documents.sha256_file(yolo_model)
    assert tag.model_sha256(yolo_model, tmp_path) == documents.sha256_file(yolo_model)  # memo
    folder = tmp_path / "yolov8n_openvino_model"
    folder.mkdir()
    (folder / "model.xml").write_text("<xml/>")
    (folder / "model.bin").write_bytes(b"\0" * 10)
    digest = tag.model_sha256(folder)
    (folder / "model.bin").write_bytes(b"\1" * 10)
    assert tag.model_sha256(folder) != digest
    assert tag.model_format(folder) == "openvino"
    assert [tag.model_format(n) for n in ("a.pt", "b.onnx", "c.tflite", "d_edgetpu.tflite")] == [
        "pt", "onnx", "tflite", "edgetpu",
    ]  # fmt: skip


# --------------------------------------------------------------------------- rooms


def stats_from(*views: list[tuple[str, float]]) -> dict[str, dict[str, Any]]:
    return tag.node_object_stats([{"class": c, "confidence": p} for c, p in view] for view in views)


def test_object_stats_from_detection_lists() -> None:
    stats = stats_from([("cup", 0.9), ("cup", 0.5), ("chair", 0.4)], [("cup", 0.7)], [])
    assert stats == {
        "chair": {"views": 1, "detections": 1, "max_confidence": 0.4, "mean_confidence": 0.4},
        "cup": {"views": 2, "detections": 3, "max_confidence": 0.9, "mean_confidence": 0.8},
    }


def test_office_nodes_get_the_room_the_table_implies(tagged: dict[str, Any]) -> None:
    nodes = nodes_of(tagged["result"].graph_document)
    for node in nodes.values():
        expected = tag.infer_room(node["object_stats"])
        assert expected is not None and node["room_inferred"] == expected
        assert (expected["room"], expected["low_confidence"]) == ("Office", False), node["id"]
        assert node["room"] == "Office" and node["room_source"] == "inferred"
        for entry in expected["evidence"]:
            assert entry["weight"] == ROOM_EVIDENCE[entry["class"]].get("Office", 0.0)
            stats = node["object_stats"][entry["class"]]
            assert (entry["views"], entry["mean_confidence"]) == (
                stats["views"],
                stats["mean_confidence"],
            )
            assert entry["weak"] == (stats["mean_confidence"] < WEAK_CONFIDENCE)
            share = WEAK_SHARE if entry["weak"] else 1.0
            assert math.isclose(
                entry["score"],
                entry["weight"] * stats["views"] * stats["mean_confidence"] * share,
                abs_tol=1e-4,
            )
    assert [e["class"] for e in nodes["desk_0"]["room_inferred"]["evidence"]][:3] == [
        "chair",
        "book",
        "bottle",
    ]


# The ways a user splits the office frames into locations ("thirds" is desk_front, desk_side
# and desk_corner; "fours" is the manifest layout of test_build); SPLIT's is checked above.
OFFICE_SPLITS = {
    "halves": (range(0, 9), range(9, 17)),
    "thirds": (range(0, 6), range(6, 12), range(12, 17)),
    "fours": (range(0, 4), range(4, 8), range(8, 12), range(12, 17)),
    "whole": (range(0, 17),),
}


@pytest.mark.parametrize("split", sorted(OFFICE_SPLITS))
def test_every_split_of_the_office_is_a_confident_office_room(
    split: str, office: dict[str, Any], config: tag.TagConfig, tagged: dict[str, Any]
) -> None:
    graph = json.loads(json.dumps(office["graph"]))
    template = graph["graph"]["nodes"][0]
    frames = [image for node in graph["graph"]["nodes"] for image in node["images"]]
    assert len(frames) == 17
    graph["graph"]["nodes"] = [
        {**template, "id": f"{split}_{index}", "images": [frames[i] for i in part]}
        for index, part in enumerate(OFFICE_SPLITS[split])
    ]
    graph["graph"]["edges"] = []
    result = tag.run(config, graph, office["images"], office["cache"])
    assert (result.tagged, result.cached) == (0, 17)
    confident = 0
    for node in result.graph_document["graph"]["nodes"]:
        guess = node["room_inferred"]
        if guess["low_confidence"]:
            # Four frames that see little but a bottle are weak evidence, near the thresholds:
            # fours_2 was a sure Office in session 7's CI and, with the same packages on
            # another machine, had a chair at 0.396 mean (weak below 0.4) and a book at 0.35.
            # Unsure, it is left without a room: never given another one.
            assert node["room"] is None and guess["reason"], (node["id"], guess)
            steady = sum(e["score"] for e in guess["evidence"] if not e["weak"])
            assert steady < tag.MIN_ROOM_EVIDENCE or guess.get("tied"), (node["id"], guess)
        else:
            assert (node["room"], node["room_source"]) == ("Office", "inferred"), guess
            confident += 1
    nodes = len(result.graph_document["graph"]["nodes"])
    # Every split but the four-way one has at least 5 frames a node: all of them sure.
    assert confident == nodes if split != "fours" else confident >= nodes - 1, split
    if split == "whole":
        (node,) = result.graph_document["graph"]["nodes"]
        assert {"chair", "book", "bottle", "cup"} <= {
            e["class"] for e in node["room_inferred"]["evidence"]
        }
        scores = node["room_inferred"]["scores"]
        assert scores["Office"] > scores["Dining"] > scores["Kitchen"]


def test_a_given_room_is_never_overridden(
    office: dict[str, Any], config: tag.TagConfig, tagged: dict[str, Any]
) -> None:
    graph = json.loads(json.dumps(office["graph"]))
    nodes = graph["graph"]["nodes"]
    nodes[0].update(room="Kitchen", room_source="manifest")
    nodes[1].update(room="Bathroom", room_source="inferred")  # an earlier inference: redone
    result = tag.run(config, graph, office["images"], office["cache"])
    assert result.tagged == 0
    tagged_nodes = nodes_of(result.graph_document)
    assert tagged_nodes["desk_0"]["room"] == "Kitchen"
    assert tagged_nodes["desk_0"]["room_source"] == "manifest"
    assert tagged_nodes["desk_0"]["room_inferred"]["room"] == "Office"  # recorded, not used
    assert tagged_nodes["desk_1"]["room"] == "Office"
    assert tagged_nodes["desk_1"]["room_source"] == "inferred"


def test_a_node_without_images_keeps_its_attributes(
    office: dict[str, Any], config: tag.TagConfig
) -> None:
    graph = json.loads(json.dumps(office["graph"]))
    graph["graph"]["nodes"].append({"id": "hall", "room": None, "objects": ["door"]})
    graph["graph"]["edges"].append({"source": "desk_3", "target": "hall", "distance": 2.0})
    result = tag.run(config, graph, office["images"], office["cache"])
    assert nodes_of(result.graph_document)["hall"] == {
        "id": "hall",
        "room": None,
        "objects": ["door"],
    }
    assert result.warnings == ("node 'hall' has no images; its attributes are kept as they are.",)


def test_a_file_that_is_not_a_model(office: dict[str, Any], tmp_path: Path) -> None:
    broken = tmp_path / "broken.tflite"
    broken.write_bytes(b"not a flatbuffer" * 64)
    with pytest.raises(tag.ModelUnavailable) as error:
        tag.run(tag.TagConfig(model=str(broken)), office["graph"], office["images"], tmp_path)
    message = str(error.value)
    assert f"model {broken}: ultralytics could not" in message
    assert "--model" in message and "REAL2SIM_MODEL" in message


def test_every_coco_class_is_in_the_table_or_gives_no_evidence(yolo_model: Path) -> None:
    import yaml

    metadata = yolo_model.with_name("yolov8n_int8.metadata.yaml")
    if not metadata.exists():
        pytest.skip(f"needs {metadata}")
    names = set(yaml.safe_load(metadata.read_text())["names"].values())
    assert len(names) == 80 and set(COCO_ROOM_EVIDENCE) <= names
    no_evidence = {"person", "cat", "dog", "backpack", "handbag", "cell phone"}
    assert names - set(COCO_ROOM_EVIDENCE) == no_evidence


def test_the_bundled_example_office_is_an_office_room_in_every_place(
    config: tag.TagConfig, tmp_path: Path
) -> None:
    """The README's first example (the office frames as JPEGs, in three places named for no
    room): every place comes out a confident Office, as the user is told it will."""
    example = Path(__file__).resolve().parent.parent / "examples" / "office_photos"
    places = sorted(folder for folder in example.iterdir() if folder.is_dir())
    assert len(places) >= 2, f"{example} should hold the example's place folders"
    photos = tmp_path / "photos"
    for place in places:
        shutil.copytree(place, photos / place.name)
    images = tmp_path / "images"
    capture = ingest.run(ingest.IngestConfig(photos=photos, working_dir=images)).document
    graph = documents.new_document("scene-graph", params={}, graph=ingest.scene_graph_data(capture))
    result = tag.run(config, graph, images, tmp_path / "cache")
    for node in result.graph_document["graph"]["nodes"]:
        guess = node["room_inferred"]
        assert (node["room"], guess["low_confidence"]) == ("Office", False), (node["id"], guess)
