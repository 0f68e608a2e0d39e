"""Compositing: real cutouts from the real TUM office frames, pasted, then found by the real model.

The frames are ingested into four nodes, placed by pycolmap (the points the support planes are
fitted to) and tagged once for the module with the int8 TFLite YOLO model. A bottle is cut out
of the frames' own detections and pasted into the other frames, on a detected table or the
fitted desk plane; the same model must find the pasted object at its recorded box, and still
find what the frames showed before. The frames' only confident "cup" is an orange waste bin cut
by the frame's edge: it is refused as a mug's picture, and the tests that need a mug give the
bin's own RGBA cutout (a test file, not a mug) as --cutout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from real2sim import composite, documents, ingest, poses, tag
from real2sim.errors import DocumentError, InputError
from real2sim.rooms import DEFAULT_OBJECT_ROOMS

SPLIT = {
    "desk_0": range(0, 5),
    "desk_1": range(5, 9),
    "desk_2": range(9, 13),
    "desk_3": range(13, 17),
}
OBJECTS = {"bottle": "bottle"}
PER_NODE = 5  # 4 nodes x 5 = 20 composites per object
MIN_RATE = {"bottle": 0.6}


@pytest.fixture(scope="module", autouse=True)
def composites_kind() -> Iterator[None]:
    """Registers the composites kind where documents.CURRENT_VERSIONS does not list it yet."""
    with pytest.MonkeyPatch.context() as patch:
        if composite.KIND not in documents.CURRENT_VERSIONS:
            patch.setitem(documents.CURRENT_VERSIONS, composite.KIND, 1)
        yield


def ingest_frames(tum_dir: Path, root: Path, max_size: int = 1600) -> dict[str, Any]:
    frames = sorted(tum_dir.glob("*.png"))
    photos = root / "photos"
    for node, indices in SPLIT.items():
        (photos / node).mkdir(parents=True)
        for index in indices:
            shutil.copyfile(frames[index], photos / node / frames[index].name)
    images = root / "images"
    capture = ingest.run(
        ingest.IngestConfig(photos=photos, working_dir=images, max_size=max_size)
    ).document
    graph = documents.new_document("scene-graph", params={}, graph=ingest.scene_graph_data(capture))
    return {"root": root, "photos": photos, "images": images, "graph": graph, "capture": capture}


@pytest.fixture(scope="module")
def office(tum_dir: Path, yolo_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The frames in four nodes, with pycolmap poses (the planes' points) and YOLO tags."""
    captured = ingest_frames(tum_dir, tmp_path_factory.mktemp("office"))
    config = poses.PosesConfig(threads=1)
    recovered = poses.run(
        config, captured["capture"], captured["graph"], captured["images"],
        captured["root"] / "colmap",
    )  # fmt: skip
    captured["poses"] = poses.poses_document(recovered, config)
    captured["model_dir"] = recovered.model_dir
    with_poses = documents.new_document("scene-graph", params={}, graph=recovered.graph_data)
    result = tag.run(
        tag.TagConfig(model=str(yolo_model)), with_poses, captured["images"],
        captured["root"] / "cache",
    )  # fmt: skip
    captured["graph"] = result.graph_document
    captured["detections"] = result.detections
    return captured


@pytest.fixture(scope="module")
def model(yolo_model: Path) -> Any:
    from ultralytics import YOLO

    return YOLO(str(yolo_model), task="detect")


def run(
    office: dict[str, Any], output: Path, assets_dir: Path | None = None, planes: bool = True,
    **options: Any,
) -> composite.CompositeResult:  # fmt: skip
    options.setdefault("per_node", PER_NODE)
    return composite.run(
        composite.CompositeConfig(**options),
        office["graph"],
        office["detections"],
        office["images"],
        output,
        assets_dir=assets_dir,
        photos_dir=office["photos"],
        poses=office["poses"] if planes else None,
        model_dir=office["model_dir"] if planes else None,
    )


@pytest.fixture(scope="module")
def made(office: dict[str, Any]) -> dict[str, composite.CompositeResult]:
    return {
        name: run(office, office["root"] / "composites" / name, object=name) for name in OBJECTS
    }


def detect(model: Any, image: Path) -> list[dict[str, Any]]:
    result = model.predict(str(image), conf=0.25, verbose=False)[0]
    return [
        {"class": result.names[int(c)], "box": b}
        for b, c in zip(result.boxes.xyxy.tolist(), result.boxes.cls.tolist(), strict=True)
    ]


@pytest.fixture(scope="module")
def found(
    made: dict[str, composite.CompositeResult], model: Any
) -> dict[str, list[list[dict[str, Any]]]]:
    """What the model sees in every composite."""
    return {
        name: [
            detect(model, result.output_dir / r["image"]) for r in result.composites["composites"]
        ]
        for name, result in made.items()
    }


def view_record(office: dict[str, Any], path: str) -> dict[str, Any]:
    return next(r for r in office["detections"]["images"] if r["path"] == path)


# --------------------------------------------------------------------------- the object is found


def test_cutouts_come_from_the_capture_s_own_detections(
    made: dict[str, composite.CompositeResult],
) -> None:
    for name, result in made.items():
        cutouts = result.composites["cutouts"]
        assert cutouts and {c["kind"] for c in cutouts} == {"capture"}
        assert {c["class"] for c in cutouts} == {OBJECTS[name]}
        sources = {c["path"] for c in cutouts}
        records = result.composites["composites"]
        # Most nodes show the desk; a node whose views show no support gets none.
        assert 3 * PER_NODE <= len(records) <= 4 * PER_NODE
        assert not sources & {r["view"]["path"] for r in records}, "pasted into its own photo"
        assert {r["view"]["read_from"] for r in records} == {"original"}


def test_the_model_finds_the_pasted_object_at_its_box(
    made: dict[str, composite.CompositeResult], found: dict[str, list[list[dict[str, Any]]]]
) -> None:
    for name, result in made.items():
        records = result.composites["composites"]
        hits = [
            max(
                (
                    composite.box_iou(d["box"], r["box"])
                    for d in seen
                    if d["class"] == OBJECTS[name]
                ),
                default=0.0,
            )
            >= 0.5
            for r, seen in zip(records, found[name], strict=True)
        ]
        rate = sum(hits) / len(hits)
        print(f"{name}: the pasted {OBJECTS[name]} found in {sum(hits)}/{len(hits)} ({rate:.0%})")
        # At its real size (about 35 px on the desk, 1.5 m away) the orange bin that stands in
        # for a mug is not a cup to this small model; the bottle is (docs/composite.md).
        if name in MIN_RATE:
            assert rate >= MIN_RATE[name], f"{name}: {rate:.0%} < {MIN_RATE[name]:.0%}"


def test_what_the_photos_showed_is_still_found(
    office: dict[str, Any],
    made: dict[str, composite.CompositeResult],
    found: dict[str, list[list[dict[str, Any]]]],
) -> None:
    kept = total = 0
    for name, result in made.items():
        for record, seen in zip(result.composites["composites"], found[name], strict=True):
            before = [
                d for d in view_record(office, record["view"]["path"])["detections"]
                if d["confidence"] >= 0.5
            ]  # fmt: skip
            for d in before:
                total += 1
                kept += any(
                    s["class"] == d["class"] and composite.box_iou(s["box"], d["box"]) >= 0.5
                    for s in seen
                )
    print(f"confident detections of the photos still found in the composites: {kept}/{total}")
    assert total > 50 and kept / total >= 0.85


# --------------------------------------------------------------------------- placement and look


SURFACES = {"dining table", "desk", "table", "counter", "bench", "bed", "couch", "shelf"}


def plane_region(
    office: dict[str, Any], path: str, support: dict[str, Any]
) -> tuple[np.ndarray, float]:
    """The convex hull (pixels) of the view's points on the recorded plane, where it was seen,
    and how far past it a base may be (the surface radius, in pixels at the median depth)."""
    scene = composite.load_scene(office["poses"], office["model_dir"], office["detections"])
    assert scene is not None
    camera = scene.cameras[path]
    points = camera.points
    depth = np.median(points @ camera.rotation[2] + camera.translation[2])
    on = np.abs(points @ np.array(support["normal"]) - support["offset"]) < 0.005 * depth
    pixels, _ = camera.project(points[on], 1.0)
    reach = 1.5 * composite.planes.SURFACE_RADIUS * camera.focal
    return cv2.convexHull(pixels.astype(np.float32)), reach


def test_every_composite_rests_on_a_support_or_a_fitted_plane(
    office: dict[str, Any], made: dict[str, composite.CompositeResult]
) -> None:
    kinds: list[str] = []
    for result in made.values():
        for record in result.composites["composites"]:
            x1, y1, x2, y2 = record["box"]
            assert (record["width"], record["height"]) == (640, 480)  # the original's size
            assert 0 < x1 < x2 < 640 and 0 < y1 < y2 < 480
            support = record["placement"]["support"]
            assert support is not None, record["id"]  # never the lower part unless asked
            kinds.append(support["kind"])
            base = ((x1 + x2) / 2, y2 - 1)
            for d in view_record(office, record["view"]["path"])["detections"]:
                if support["kind"] == "detection" and d["box"] == support["box"]:
                    continue
                dx1, dy1, dx2, dy2 = d["box"]
                stands_on = d["class"] in SURFACES and dx1 <= base[0] <= dx2 and dy1 <= y2 <= dy2
                if not (support["kind"] == "plane" and stands_on):
                    assert composite.box_iou(d["box"], record["box"]) == 0.0, (record["id"], d)
            if support["kind"] == "detection":
                sx1, sy1, sx2, sy2 = support["box"]
                band = composite.SUPPORT_SURFACES[support["class"]]
                inset = band.inset * (sx2 - sx1)
                assert sx1 + inset - 2 <= x1 and x2 <= sx2 - inset + 2
                top, bottom = sy1 + band.top * (sy2 - sy1), sy1 + band.bottom * (sy2 - sy1)
                assert top - 3 <= y2 <= bottom + 3, (record["id"], top, y2, bottom)
            else:
                hull, reach = plane_region(office, record["view"]["path"], support)
                for x in (x1 + 0.2 * (x2 - x1), base[0], x2 - 0.2 * (x2 - x1)):
                    inside = cv2.pointPolygonTest(hull, (float(x), float(y2)), True)
                    assert inside >= -reach, (record["id"], inside, reach)
            assert record["scale_factor"] <= composite.MAX_UPSCALE
            assert 0 < record["plausibility"] <= 1
            assert abs(record["placement"]["rotation"]) <= 8.0
    print(f"supports: {dict(sorted((k, kinds.count(k)) for k in set(kinds)))}")
    assert "plane" in kinds


def test_views_without_support_are_skipped_and_counted(
    office: dict[str, Any], made: dict[str, composite.CompositeResult]
) -> None:
    scene = composite.load_scene(office["poses"], office["model_dir"], office["detections"])
    assert scene is not None
    scene = composite.planes.level_scene(scene)
    for name, result in made.items():
        document = result.composites
        assert isinstance(document["warnings"], list) and document["warnings"] == list(
            result.warnings
        )
        skipped = [s for s in document["skipped"] if s["reason"] == "no support"]
        assert document["views"]["no_support"] == len(skipped)
        supports = set(composite.supports_for(name))
        for entry in skipped:
            record = view_record(office, entry["view"])
            assert not {d["class"] for d in record["detections"]} & supports
            assert composite.fit_view_plane(scene, entry["view"], record["sha256"]) is None
        if skipped:
            assert any("show nothing the" in w and "skipped" in w for w in result.warnings)


def test_without_support_nothing_is_pasted_unless_anywhere(
    office: dict[str, Any], tmp_path: Path
) -> None:
    # No detected support class and no poses: no view shows anything the bottle can rest on.
    with pytest.raises(InputError, match=r"of \d+ view\(s\) tried, \d+ show nothing.*--anywhere"):
        run(office, tmp_path / "none", object="bottle", supports=(), planes=False, per_node=1)
    assert not (tmp_path / "none" / "composites.json").exists()
    anywhere = run(office, tmp_path / "any", object="bottle", supports=(), planes=False,
                   anywhere=True, per_node=1)  # fmt: skip
    for record in anywhere.composites["composites"]:
        assert record["placement"]["support"] is None
        assert record["box"][3] >= 0.55 * 480 - 3  # the lower part of the image
        assert record["plausibility"] <= 0.3


def test_an_object_goes_on_the_table_when_one_is_seen(
    office: dict[str, Any], tmp_path: Path
) -> None:
    # desk_0's second frame is the only one where the model sees the desk ("dining table").
    result = run(office, tmp_path / "on", object="bottle", nodes=("desk_0",), planes=False,
                 anywhere=True)  # fmt: skip
    on_table = [r for r in result.composites["composites"] if r["placement"]["support"]]
    assert on_table and all(r["placement"]["support"]["class"] == "dining table" for r in on_table)
    assert all(r["placement"]["size_from"] == "support" for r in on_table)
    # Support-relative size: the bottle's 0.25 m against the table's 1.4 m.
    for r in on_table:
        sx1, _, sx2, _ = r["placement"]["support"]["box"]
        expected = composite.OBJECT_SIZES["bottle"] / 1.4 * (sx2 - sx1)
        assert 0.75 * expected <= r["placement"]["size"] <= 1.15 * expected


def test_sizes_on_a_plane_come_from_its_depth(made: dict[str, composite.CompositeResult]) -> None:
    on_plane = [
        r
        for result in made.values()
        for r in result.composites["composites"]
        if r["placement"]["support"]["kind"] == "plane"
    ]
    assert on_plane
    scale = made["bottle"].composites["scale"]
    assert scale["from"] == "detections" and scale["up_from"] == "dominant plane"
    for r in on_plane:
        placement = r["placement"]
        # The desk is 0.5-1 m below a hand-held camera, 1-3 m away.
        assert 0.3 <= r["placement"]["support"]["height_below_camera"] <= 1.2
        assert 0.8 <= placement["depth"] <= 3.5
        expected = composite.OBJECT_SIZES[r["object"]] * placement["pixels_per_metre"]
        assert 0.85 * expected <= placement["size"] <= 1.15 * expected


def border_change(image: np.ndarray, original: np.ndarray, box: list[int]) -> float:
    """The largest change along the top edge and the upper sides of the box, 6 px outside (the
    feathered edge fades out within them)."""
    x1, y1, x2, y2 = box
    x1, y1, x2 = max(0, x1 - 6), max(0, y1 - 6), min(image.shape[1] - 1, x2 + 5)
    upper = y1 + (y2 - y1) // 2
    diff = np.abs(image.astype(int) - original.astype(int)).max(axis=2)
    return float(max(diff[y1, x1:x2].max(), diff[y1:upper, x1].max(), diff[y1:upper, x2].max()))


@pytest.mark.parametrize("blend", ["alpha", "poisson"])
def test_no_box_edge_only_the_object_changes(
    office: dict[str, Any], tmp_path: Path, blend: str
) -> None:
    result = run(office, tmp_path, object="bottle", blend=blend, per_node=2)
    for record in result.composites["composites"]:
        image = cv2.imread(str(result.output_dir / record["image"]))
        original = cv2.imread(str(office["photos"] / record["view"]["path"]))
        assert border_change(image, original, record["box"]) <= 2
        x1, y1, x2, y2 = record["box"]
        changed = np.abs(image.astype(int) - original.astype(int)).max(axis=2) > 3
        outside = changed.copy()
        reach = 4 + (x2 - x1) // 2  # the contact shadow spreads below and beside the base
        outside[max(0, y1 - 6) : y2 + reach, max(0, x1 - reach) : x2 + reach] = False
        assert not outside.any()
        assert changed[y1:y2, x1:x2].mean() > 0.3


def test_seamless_clone_keeps_the_source_where_it_is() -> None:
    # _blend relies on this: with the centre at (x + w // 2, y + h // 2) of the mask's
    # bounding box, cv2.seamlessClone leaves the source at its own place.
    for width, height in ((30, 50), (31, 51)):
        dst = np.full((100, 120, 3), 100, np.uint8)
        src = dst.copy()
        src[40, 45] = 255
        mask = np.zeros((100, 120), np.uint8)
        mask[20 : 20 + height, 30 : 30 + width] = 255
        x, y, w, h = cv2.boundingRect(mask)
        out = cv2.seamlessClone(src, dst, mask, (x + w // 2, y + h // 2), cv2.NORMAL_CLONE)
        change = np.abs(out.astype(int) - dst).sum(axis=2)
        assert np.unravel_index(change.argmax(), change.shape) == (40, 45)


# --------------------------------------------------------------------------- what is written


def test_labels_load_in_ultralytics(
    made: dict[str, composite.CompositeResult], monkeypatch: pytest.MonkeyPatch
) -> None:
    from ultralytics.data import YOLODataset
    from ultralytics.data import utils as data_utils

    # check_det_dataset ends by fetching a font for plots; nothing is downloaded in tests.
    monkeypatch.setattr(data_utils, "check_font", lambda *args, **kwargs: None)
    result = made["bottle"]
    data = data_utils.check_det_dataset(str(result.output_dir / "data.yaml"), autodownload=False)
    assert data["names"] == {0: "bottle"} and data["nc"] == 1
    records = {r["image"]: r for r in result.composites["composites"]}
    seen = 0
    for split in ("train", "val"):
        dataset = YOLODataset(img_path=data[split], data=data, task="detect", augment=False)
        for label in dataset.labels:
            record = records[Path(label["im_file"]).relative_to(result.output_dir).as_posix()]
            assert label["shape"] == (record["height"], record["width"])
            assert label["cls"].tolist() == [[0.0]]
            cx, cy, w, h = label["bboxes"][0].tolist()
            x1, y1, x2, y2 = record["box"]
            assert abs(cx * 640 - (x1 + x2) / 2) < 0.01 and abs(w * 640 - (x2 - x1)) < 0.01
            assert abs(cy * 480 - (y1 + y2) / 2) < 0.01 and abs(h * 480 - (y2 - y1)) < 0.01
            seen += 1
    assert seen == len(records)  # train and val split the composites between them
    assert {r["split"] for r in records.values()} == {"train", "val"}


def test_coco_json(made: dict[str, composite.CompositeResult]) -> None:
    result = made["bottle"]
    coco = json.loads((result.output_dir / "coco.json").read_text())
    assert coco["categories"] == [{"id": 1, "name": "bottle", "supercategory": "portable object"}]
    records = result.composites["composites"]
    assert [i["file_name"] for i in coco["images"]] == [r["image"] for r in records]
    for annotation, record in zip(coco["annotations"], records, strict=True):
        x1, y1, x2, y2 = record["box"]
        assert annotation["bbox"] == [x1, y1, x2 - x1, y2 - y1]
        assert 0.3 * (x2 - x1) * (y2 - y1) < annotation["area"] <= (x2 - x1) * (y2 - y1)
        polygon = np.array(annotation["segmentation"][0]).reshape(-1, 2)
        assert len(polygon) >= 3
        assert polygon[:, 0].min() >= x1 and polygon[:, 0].max() < x2
        assert polygon[:, 1].min() >= y1 and polygon[:, 1].max() < y2


def test_the_composites_are_views_of_their_nodes(
    office: dict[str, Any], made: dict[str, composite.CompositeResult], tmp_path: Path
) -> None:
    result = made["bottle"]
    documents.validate_document(result.graph_document)
    documents.validate_document(result.composites)
    documents.read_document(result.output_dir / "composites.json", expected=composite.KIND)
    assert result.graph_document["inputs"][-1]["kind"] == "composites"
    records = {r["sha256"]: r for r in result.composites["composites"]}
    per_node = {n: sum(r["node"] == n for r in records.values()) for n in SPLIT}
    for node in result.graph_document["graph"]["nodes"]:
        synthetic = [entry for entry in node["images"] if entry.get("synthetic")]
        real = [entry for entry in node["images"] if not entry.get("synthetic")]
        assert len(synthetic) == per_node[node["id"]] <= PER_NODE
        assert len(real) == len(SPLIT[node["id"]])
        for entry in synthetic:
            file = office["images"] / entry["working_copy"]  # resolves like a working copy
            assert documents.sha256_file(file) == entry["sha256"]
            record = records[entry["sha256"]]
            assert (record["node"], entry["object"], entry["box"]) == (
                node["id"],
                "bottle",
                record["box"],
            )
    # Compositing the same object again replaces its views; another object's stay.
    rgba, _, _ = bin_cutout(office, tmp_path / "cutouts")
    again = composite.run(
        composite.CompositeConfig(
            object="mug", cutout=rgba, per_node=1, resolution="working", anywhere=True
        ),
        made["bottle"].graph_document,
        office["detections"],
        office["images"],
        tmp_path / "mug",
    )
    for node in again.graph_document["graph"]["nodes"]:
        objects = [entry["object"] for entry in node["images"] if entry.get("synthetic")]
        bottles = sum(r["node"] == node["id"] for r in made["bottle"].composites["composites"])
        assert sorted(objects) == ["bottle"] * bottles + ["mug"]
    sheet = composite.draw_contact_sheet(
        result.output_dir / "composites.json", tmp_path / "sheet.png"
    )
    pixels = cv2.imread(str(sheet))
    assert pixels is not None and pixels.shape[1] == 4 * 360 + 5 * 8
    assert not any(w is None for w in result.composites["warnings"])


def test_same_seed_same_bytes(office: dict[str, Any], tmp_path: Path) -> None:
    def files(folder: Path) -> dict[str, bytes]:
        return {
            p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*"))
            if p.is_file()
        }

    options = {"object": "bottle", "per_node": 2, "nodes": ("desk_1", "desk_2"), "seed": 7}
    first = run(office, tmp_path / "a", **options)
    made_first = files(tmp_path / "a")
    shutil.rmtree(tmp_path / "a")
    again = run(office, tmp_path / "a", **options)
    assert files(tmp_path / "a") == made_first
    assert len([name for name in made_first if name.startswith("images/")]) == 4
    assert documents.dumps(first.graph_document) == documents.dumps(again.graph_document)
    # Elsewhere, the same files: nothing written depends on where the output goes.
    run(office, tmp_path / "b", **options)
    assert files(tmp_path / "b") == made_first
    # In another process too (GrabCut draws from OpenCV's global generator, which is seeded).
    (tmp_path / "graph.json").write_text(json.dumps(office["graph"]))
    (tmp_path / "detections.json").write_text(json.dumps(office["detections"]))
    (tmp_path / "poses.json").write_text(json.dumps(office["poses"]))
    script = f"""
import json
from pathlib import Path
from real2sim import composite, documents
documents.CURRENT_VERSIONS.setdefault(composite.KIND, 1)
tmp = Path({str(tmp_path)!r})
composite.run(
    composite.CompositeConfig(object="bottle", per_node=2, nodes=("desk_1", "desk_2"), seed=7),
    json.loads((tmp / "graph.json").read_text()),
    json.loads((tmp / "detections.json").read_text()),
    Path({str(office["images"])!r}),
    tmp / "p",
    photos_dir=Path({str(office["photos"])!r}),
    poses=json.loads((tmp / "poses.json").read_text()),
    model_dir=Path({str(office["model_dir"])!r}),
)
"""
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    assert files(tmp_path / "p") == made_first
    other = run(office, tmp_path / "c", **{**options, "seed": 8})
    assert [r["sha256"] for r in other.composites["composites"]] != [
        r["sha256"] for r in first.composites["composites"]
    ]
    # A re-run with fewer composites leaves no stale images behind.
    run(office, tmp_path / "a", **{**options, "per_node": 1})
    assert sorted(p.name for p in (tmp_path / "a" / "images").iterdir()) == [
        "desk_1-000.png", "desk_2-000.png",
    ]  # fmt: skip


def test_working_copies_when_asked(office: dict[str, Any], tum_dir: Path, tmp_path: Path) -> None:
    # The same photos with working copies at half size: the detections (in the originals'
    # pixels) still apply; "working" pastes into the 320x240 copies, "original" into the photos.
    small = ingest_frames(tum_dir, tmp_path / "small", max_size=320)
    for resolution, size in (("working", (320, 240)), ("original", (640, 480))):
        result = composite.run(
            composite.CompositeConfig(
                object="bottle", per_node=1, resolution=resolution, anywhere=True
            ),
            small["graph"],
            office["detections"],
            small["images"],
            tmp_path / resolution,
            photos_dir=small["photos"],
        )
        for record in result.composites["composites"]:
            assert (record["width"], record["height"]) == size
            assert record["view"]["read_from"] == resolution
            assert record["box"][2] <= size[0] and record["box"][3] <= size[1]


# --------------------------------------------------------------------------- other sources


def bin_cutout(office: dict[str, Any], folder: Path) -> tuple[Path, Path, list[int]]:
    """An RGBA PNG of the orange bin (GrabCut from its detection), and the photo it is in."""

    def whole_cup(d: dict[str, Any]) -> bool:
        return d["class"] == "cup" and d["confidence"] > 0.3 and 5 < d["box"][1] < d["box"][3] < 470

    record = next(r for r in office["detections"]["images"] if any(map(whole_cup, r["detections"])))
    box = next(d["box"] for d in record["detections"] if whole_cup(d))
    photo = office["photos"] / record["path"]
    pixels = cv2.imread(str(photo))
    x1, y1, x2, y2 = (round(v) for v in box)
    mask = composite.grabcut(pixels, (x1 - 2, y1 - 2, x2 - x1 + 4, y2 - y1 + 4), core=True)
    rgba = np.dstack([pixels, mask])[y1 - 10 : y2 + 10, x1 - 10 : x2 + 10]
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "bin.png"), rgba)
    return folder / "bin.png", photo, [x1 - 2, y1 - 2, x2 + 2, y2 + 2]


def test_cutout_rgba_photo_with_box_and_asset_folder(
    office: dict[str, Any], tmp_path: Path
) -> None:
    rgba, photo, box = bin_cutout(office, tmp_path / "cutouts")
    kinds = {
        "rgba": run(office, tmp_path / "1", object="mug", per_node=1, cutout=rgba),
        "photo": run(
            office, tmp_path / "2", object="mug", per_node=1, cutout=photo, box=tuple(box)
        ),
    }
    assets = tmp_path / "objects"
    (assets / "mug").mkdir(parents=True)
    shutil.copyfile(rgba, assets / "mug" / "my-mug.png")
    kinds["asset"] = run(office, tmp_path / "3", object="Mug", per_node=1, assets_dir=assets)
    for label, result in kinds.items():
        (cutout,) = result.composites["cutouts"]
        assert cutout["segmentation"] == ("grabcut" if label == "photo" else "alpha")
        assert cutout["kind"] == {"rgba": "cutout", "photo": "cutout", "asset": "asset"}[label]
        # Without the capture's appearance the size is the support's, or from the depth.
        assert {r["placement"]["size_from"] for r in result.composites["composites"]} <= {
            "focal", "support",
        }  # fmt: skip
        assert any(entry["kind"].startswith("object-") for entry in result.composites["inputs"])
    (cutout,) = kinds["photo"].composites["cutouts"]
    assert cutout["box"] == box and 0.6 < cutout["width"] / (box[2] - box[0]) <= 1.0


def test_focal_length_sets_the_size_where_poses_exist(
    office: dict[str, Any], tmp_path: Path
) -> None:
    rgba, _, _ = bin_cutout(office, tmp_path / "cutouts")
    camera = {"model": "SIMPLE_RADIAL", "width": 640, "height": 480, "params": [535.4, 320, 240, 0]}
    poses = {
        "cameras": {"1": camera},
        "images": [
            {"path": r["path"], "camera_id": 1, "registered": True}
            for r in office["detections"]["images"]
        ],
    }
    calls: list[tuple[int, int]] = []
    result = composite.run(
        composite.CompositeConfig(
            object="mug", cutout=rgba, supports=(), distance=1.5, anywhere=True
        ),
        office["graph"],
        office["detections"],
        office["images"],
        tmp_path / "out",
        photos_dir=office["photos"],
        poses=poses,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls == [(done, 8) for done in range(9)]
    expected = 535.4 * composite.OBJECT_SIZES["mug"] / 1.5
    for record in result.composites["composites"]:
        assert record["placement"]["size_from"] == "focal"
        assert 0.8 * expected <= record["placement"]["size"] <= 1.1 * expected


# --------------------------------------------------------------------------- errors


def test_no_picture_of_the_object_says_the_three_ways(
    office: dict[str, Any], tmp_path: Path
) -> None:
    with pytest.raises(InputError) as error:
        run(office, tmp_path / "hat", object="hat", assets_dir=tmp_path / "objects")
    message = str(error.value)
    assert "'hat'" in message and "--cutout PATH" in message
    assert str(tmp_path / "objects" / "hat") in message and "(3)" in message
    assert not (tmp_path / "hat").exists()
    # A COCO object that the capture does not show: the third way says to photograph it.
    detections = json.loads(json.dumps(office["detections"]))
    for record in detections["images"]:
        record["detections"] = [d for d in record["detections"] if d["class"] != "cup"]
    with pytest.raises(InputError, match=r"--cutout PATH.*objects/mug.*no usable detection of cup"):
        composite.run(
            composite.CompositeConfig(object="mug", resolution="working"),
            office["graph"],
            detections,
            office["images"],
            tmp_path / "mug",
            assets_dir=Path("objects"),
        )


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"box": (1, 2, 30, 40)}, "--box says where the object is in the --cutout photo"),
        ({"per_node": 0}, "--per-node must be a positive number"),
        ({"blend": "multiply"}, "--blend must be one of alpha, poisson"),
        ({"nodes": ("desk_9",)}, "'desk_9' is not a node of the graph"),
        ({"object": " "}, "--object is empty"),
        ({"colour_match": 2}, "colour_match must be a number from 0 to 1"),
        ({"cutout": Path("/nonexistent/mug.png")}, "no such file"),
    ],
)
def test_bad_options(
    office: dict[str, Any], tmp_path: Path, options: dict[str, Any], message: str
) -> None:
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        run(office, tmp_path, **{"object": "mug", **options})


def test_original_photos_need_the_photo_folder_and_documents_their_kind(
    office: dict[str, Any], tmp_path: Path
) -> None:
    config = composite.CompositeConfig(object="mug")
    with pytest.raises(InputError, match="needs the photo folder"):
        composite.run(config, office["graph"], office["detections"], office["images"], tmp_path)
    with pytest.raises(DocumentError, match="expected real2sim/detections"):
        composite.run(
            config,
            office["graph"],
            office["graph"],
            office["images"],
            tmp_path,
            photos_dir=office["photos"],
        )


# --------------------------------------------------------------------------- hostile findings


def test_a_capture_cutout_needs_a_confident_detection(
    office: dict[str, Any], tmp_path: Path
) -> None:
    # Without the bin's 0.65 detection (cut by the frame), the best "cup" left is under 0.5:
    # it may be anything, so it is refused, and the message says so and what to do.
    detections = json.loads(json.dumps(office["detections"]))
    for record in detections["images"]:
        record["detections"] = [
            d for d in record["detections"] if not (d["class"] == "cup" and d["confidence"] > 0.6)
        ]
    best = max(
        d["confidence"]
        for r in detections["images"]
        for d in r["detections"]
        if d["class"] == "cup"
    )
    assert best < 0.5

    def paste(**options: Any) -> composite.CompositeResult:
        return composite.run(
            composite.CompositeConfig(object="mug", per_node=1, **options),
            office["graph"],
            detections,
            office["images"],
            tmp_path / str(len(options)),
            photos_dir=office["photos"],
            poses=office["poses"],
            model_dir=office["model_dir"],
        )

    with pytest.raises(InputError) as refused:
        paste()
    message = str(refused.value)
    assert f"confidence {best:.2f}, under --min-source-conf 0.5" in message
    assert "--cutout PATH" in message and "(2) PNG files in" in message
    lowered = paste(min_source_conf=0.3)
    assert {c["kind"] for c in lowered.composites["cutouts"]} == {"capture"}
    assert min(c["confidence"] for c in lowered.composites["cutouts"]) >= 0.3


def test_a_cut_off_detection_is_never_the_object_s_picture(
    office: dict[str, Any], tmp_path: Path
) -> None:
    # The frames' only confident "cup" is the orange bin, its box cut by the frame's bottom
    # edge: a cut-off object (and no mug). It is refused, and the error says why and gives the
    # three ways to give a picture. The other sources still work.
    cups = [
        (d["confidence"], r["path"])
        for r in office["detections"]["images"]
        for d in r["detections"]
        if d["class"] == "cup" and d["confidence"] >= 0.5
    ]
    assert cups, "the frames' bin is no longer detected as a cup"
    with pytest.raises(InputError) as refused:
        run(office, tmp_path / "mug", object="mug", per_node=1)
    message = str(refused.value)
    assert f"(best {max(cups)[0]:.2f}) all touch the frame's edge" in message
    assert "--cutout PATH" in message and "(2) PNG files in" in message
    assert "cut-off object" in message and not (tmp_path / "mug").exists()
    rgba, _, _ = bin_cutout(office, tmp_path / "cutouts")
    given = run(office, tmp_path / "given", object="mug", per_node=1, cutout=rgba)
    assert {c["kind"] for c in given.composites["cutouts"]} == {"cutout"}


def small_cutout(office: dict[str, Any], folder: Path, height: int) -> Path:
    """The bin's RGBA cutout scaled to ``height`` pixels."""
    rgba, _, _ = bin_cutout(office, folder)
    pixels = cv2.imread(str(rgba), cv2.IMREAD_UNCHANGED)
    width = max(1, round(pixels.shape[1] * height / pixels.shape[0]))
    small = cv2.resize(pixels, (width, height), interpolation=cv2.INTER_AREA)
    path = folder / f"bin-{height}.png"
    cv2.imwrite(str(path), small)
    return path


def test_an_enlarged_cutout_is_warned_and_past_the_limit_refused(
    office: dict[str, Any], tmp_path: Path
) -> None:
    sized = run(
        office,
        tmp_path / "sized",
        object="mug",
        per_node=2,
        cutout=small_cutout(office, tmp_path, 14),
    )
    factors = [r["scale_factor"] for r in sized.composites["composites"]]
    assert max(factors) > composite.UPSCALE_WARNING
    assert all(f <= composite.MAX_UPSCALE for f in factors)
    assert any("enlarge the mug's picture more than 2x" in w for w in sized.warnings)
    with pytest.raises(InputError, match=r"\d+ would enlarge its picture too much"):
        run(
            office,
            tmp_path / "tiny",
            object="mug",
            per_node=1,
            cutout=small_cutout(office, tmp_path, 5),
        )


def test_the_view_s_blur_and_noise_are_given_to_the_object(
    office: dict[str, Any], tmp_path: Path
) -> None:
    """A sharp cutout pasted into a blurred, noisy frame gets that blur and noise."""
    rgba, _, _ = bin_cutout(office, tmp_path)
    views = composite.views.collect_views(
        office["graph"]["graph"], office["detections"], ("desk_1",), []
    )
    view = views["desk_1"][0]
    photo = cv2.imread(str(office["photos"] / view.path))
    blurred = cv2.GaussianBlur(photo, (0, 0), sigmaX=3.0, sigmaY=1.0)
    noise = np.random.default_rng(0).normal(0, 6, photo.shape[:2])[:, :, None]
    degraded = np.clip(blurred + noise, 0, 255).astype(np.uint8)
    view.pixels = degraded
    config = composite.CompositeConfig(object="mug", cutout=rgba, anywhere=True, shadow=False)
    cutouts = composite.cutouts.find_cutouts(
        config, "mug", ("cup",), views, office["images"], office["photos"], None, []
    )
    setting = composite.Setting(config, "mug", (), anywhere=True)
    layer = composite.make_layer(degraded, cutouts[0], view, setting, np.random.default_rng(1))
    assert isinstance(layer, composite.Layer)
    target = composite.estimate_look(degraded)
    assert target is not None and target.blur[0] > target.blur[1] + 0.6  # like motion along x
    look = layer.look
    assert look["blur_added"][0] > 1.5 and look["noise_added"] > 3, (target, look)
    inside = cv2.erode((layer.alpha > 0.9).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    pasted = composite.estimate_look(layer.colour, inside)
    assert pasted is not None
    assert abs(pasted.noise - target.noise) < 0.5 * target.noise
    assert look["blur_added"][0] > look["blur_added"][1]  # more across x, as in the view


def test_objects_go_only_where_the_dom_or_their_rooms_put_them(
    office: dict[str, Any], tmp_path: Path
) -> None:
    rooms = {node["id"]: node.get("room") for node in office["graph"]["graph"]["nodes"]}
    assert "Office" in rooms.values(), rooms
    with pytest.raises(InputError, match=r"the toothbrush lives in .*Bathroom.*--nodes"):
        run(office, tmp_path / "brush", object="toothbrush", per_node=1)
    rgba, _, _ = bin_cutout(office, tmp_path / "cutouts")  # the capture has no mug
    dom = {"objects": [{"name": "mug"}], "episodes": [{"paths": {"mug": ["desk_2", "desk_0"]}}]}
    result = composite.run(
        composite.CompositeConfig(object="mug", cutout=rgba, per_node=1),
        office["graph"],
        office["detections"],
        office["images"],
        tmp_path / "dom",
        photos_dir=office["photos"],
        poses=office["poses"],
        model_dir=office["model_dir"],
        dom=dom,
    )
    assert result.composites["nodes"]["from"] == "dom"
    assert {r["node"] for r in result.composites["composites"]} <= {"desk_0", "desk_2"}
    office_nodes = sorted(n for n, room in rooms.items() if room == "Office")
    by_rooms = run(office, tmp_path / "rooms", object="mug", cutout=rgba, per_node=1)
    assert by_rooms.composites["nodes"] == {
        "chosen": office_nodes,
        "from": "rooms",
        "rooms": list(DEFAULT_OBJECT_ROOMS["mug"]),
    }


def test_bad_option_values_on_the_command_line(tmp_path: Path) -> None:
    """``composite --min-source-conf 2`` and a huge --blend are one line each, exit 1."""
    shutil.copytree(Path(__file__).parent.parent / "examples" / "lab_photos", tmp_path / "lab")
    environment = {**os.environ, "REAL2SIM_MODEL": "none"}
    command = [sys.executable, "-m", "real2sim"]
    built = subprocess.run(
        [*command, "build", "lab"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=environment,
    )
    assert built.returncode == 0, built.stderr
    for options, message in (
        (["--min-source-conf", "2"], "--min-source-conf must be a number from 0 to 1, got 2.0"),
        (["--blend", "x" * 5000], "--blend must be one of alpha, poisson, got 'xxx"),
    ):
        done = subprocess.run(
            [*command, "composite", "--object", "mug", *options],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
            env=environment,
        )
        assert done.returncode == 1 and "Traceback" not in done.stderr
        line = " ".join(done.stderr.split())
        assert message in line and len(line) < 600, line
    # The lab's toothbrush lives in the bathroom: only that node gets composites. The lab is
    # untagged here: without the supports its capture.yaml marks, no support is known, so its
    # views are skipped unless --anywhere.
    manifest = tmp_path / "lab" / "capture.yaml"
    marked = manifest.read_text()
    manifest.write_text(marked.split("\nsupports:")[0] + "\n", encoding="utf-8")
    rebuilt = subprocess.run(
        [*command, "build", "lab"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env=environment,
    )  # fmt: skip
    assert rebuilt.returncode == 0, rebuilt.stderr
    done = subprocess.run(
        [*command, "composite", "--object", "toothbrush"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=environment,
    )
    line = " ".join(done.stderr.split())
    assert done.returncode == 1 and "bathroom: 2 no support" in line and "--anywhere" in line
    manifest.write_text(marked, encoding="utf-8")  # the sink marked again: it holds the brush
    rebuilt = subprocess.run(
        [*command, "build", "lab"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env=environment,
    )  # fmt: skip
    assert rebuilt.returncode == 0, rebuilt.stderr
    done = subprocess.run(
        [*command, "composite", "--object", "toothbrush", "--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=environment,
    )
    assert done.returncode == 0, done.stderr
    record = next(
        (tmp_path / "lab" / ".real2sim" / "composites" / "toothbrush").glob("*/composites.json")
    )
    made = json.loads(record.read_text())
    assert {r["node"] for r in made["composites"]} == {"bathroom"}
    assert {r["placement"]["support"]["source"] for r in made["composites"]} == {"manifest"}
    assert isinstance(made["warnings"], list)
