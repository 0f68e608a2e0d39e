"""``real2sim render``: the DOM's first-person views, on the real office example.

The bundled example (the TUM office frames in three nodes) is built once for the module with
pycolmap poses and the int8 TFLite YOLO model, then domified with a habits file that puts a mug
and a bottle at its nodes. The bottle is cut from the capture's own detections; the capture's
only "cup" is an orange bin cut by the frame's edge, which composite refuses, so the "mug" is
that bin's own RGBA cutout put in the workspace's objects/mug/ (a test picture, not a mug).
Renders run through the library and as real ``python -m real2sim`` subprocesses.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from real2sim import composite, documents, render
from real2sim.errors import InputError
from real2sim.imaging import read_upright
from real2sim.workspace import Workspace

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "office_photos"
NODES = ("desk_front", "desk_corner", "desk_side")
STEPS = 8
HABITS = "".join(f"{name}:\n  nodes: [{', '.join(NODES)}]\n" for name in ("mug", "bottle"))


def real2sim(*args: Any, cwd: Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    environment = {**os.environ, "REAL2SIM_MODEL": "none"}
    environment.pop("REAL2SIM_WORKSPACE", None)
    done = subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env=environment,
    )
    if check:
        assert done.returncode == 0, done.stderr
    return done


@pytest.fixture(scope="module")
def office(yolo_model: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("render")
    shutil.copytree(EXAMPLE, root / "office")
    real2sim("build", "office", "--poses", "--model", yolo_model, "--episodes", "2", cwd=root)
    workspace = Workspace(root / "office" / ".real2sim")
    bin_asset(workspace, workspace.root / "objects" / "mug" / "bin.png")
    (root / "habits.yaml").write_text(HABITS, encoding="utf-8")
    dom = root / "mug-bottle.dom.json"
    real2sim(
        "domify",
        "--habits",
        "habits.yaml",
        "--steps",
        STEPS,
        "--episodes",
        "2",
        "--scenario",
        "random",
        "-o",
        dom,
        cwd=root,
    )
    return {
        "root": root,
        "dom": dom,
        "workspace": workspace,
        "document": json.loads(dom.read_text()),
    }


def bin_asset(workspace: Workspace, path: Path) -> None:
    """The capture's most confident "cup" (the orange bin) as an RGBA PNG at ``path``."""
    head = workspace.head()
    assert head is not None
    detections = workspace.output_in_chain(head, "detections")
    assert detections is not None
    records = documents.read_document(detections)["images"]
    _, view, box = max(
        (d["confidence"], r["path"], d["box"])
        for r in records
        for d in r["detections"]
        if d["class"] == "cup"
    )
    pixels = cv2.imread(str(EXAMPLE / view))
    x1, y1, x2, y2 = (round(v) for v in box)
    x2, y2 = min(x2, pixels.shape[1] - 1), min(y2, pixels.shape[0] - 1)
    mask = composite.grabcut(pixels, (x1, y1, x2 - x1, y2 - y1), core=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.dstack([pixels, mask])[y1:y2, x1:x2])


def draw(office: dict[str, Any], output: Path, **options: Any) -> render.RenderResult:
    config = render.RenderConfig(output=output, **options)
    return render.render(config, office["dom"], office["workspace"])


def dom_objects_at(office: dict[str, Any], node: str, t: int, episode: int = 1) -> list[str]:
    paths = office["document"]["episodes"][episode - 1]["paths"]
    return [name for name in ("mug", "bottle") if paths[name][t - 1] == node]


def photo_of(office: dict[str, Any], view: str) -> np.ndarray:
    return read_upright(office["root"] / "office" / view, "photo")[:, :, :3]


# --------------------------------------------------------------------------- what is drawn


def test_a_view_holds_exactly_the_objects_the_dom_puts_there(
    office: dict[str, Any], yolo_model: Path, tmp_path: Path
) -> None:
    from ultralytics import YOLO

    model = YOLO(str(yolo_model), task="detect")
    pasted = found = 0
    for node in NODES:
        for t in range(1, STEPS + 1):
            output = tmp_path / f"{node}-{t}.png"
            (made,) = draw(office, output, node=node, t=t).frames
            assert [o["object"] for o in made["objects"]] == dom_objects_at(office, node, t)
            assert made["missing"] == []
            image = cv2.imread(str(output))
            change = np.abs(image.astype(int) - photo_of(office, made["view"]).astype(int))
            changed = change.max(axis=2) > 3
            boxes = [o["box"] for o in made["objects"]]
            for first, box in enumerate(boxes):  # never over one another
                assert all(composite.box_iou(box, other) == 0 for other in boxes[first + 1 :])
                x1, y1, x2, y2 = box
                assert changed[y1:y2, x1:x2].mean() > 0.3
                reach = 4 + (x2 - x1) // 2  # the feathered edge and the contact shadow
                changed[max(0, y1 - 6) : y2 + reach, max(0, x1 - reach) : x2 + reach] = False
            assert not changed.any(), (node, t)  # nothing but the objects changed
            seen = model.predict(str(output), conf=0.25, verbose=False)[0]
            for entry in made["objects"]:
                if entry["object"] != "bottle":
                    continue  # the "mug" is an orange bin, no cup at its real size
                pasted += 1
                found += any(
                    seen.names[int(c)] == "bottle" and composite.box_iou(b, entry["box"]) >= 0.5
                    for b, c in zip(seen.boxes.xyxy.tolist(), seen.boxes.cls.tolist(), strict=True)
                )
    print(f"pasted bottles found by the detector: {found}/{pasted}")
    assert pasted >= 4 and found >= 0.5 * pasted


def test_the_same_render_gives_the_same_bytes_from_the_cache_or_not(
    office: dict[str, Any], tmp_path: Path
) -> None:
    node, t = next(
        (n, t) for n in NODES for t in range(1, STEPS + 1) if dom_objects_at(office, n, t)
    )
    first = draw(office, tmp_path / "a.png", node=node, t=t)
    again = draw(office, tmp_path / "b.png", node=node, t=t)
    assert again.layers_made == 0  # every per-(node, object, view) composite came from the cache
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    shutil.rmtree(office["workspace"].root / render.LAYERS_DIRNAME)
    real2sim(
        "render",
        office["dom"],
        "--node",
        node,
        "--t",
        t,
        "-o",
        tmp_path / "c.png",
        cwd=office["root"],
    )
    assert (tmp_path / "c.png").read_bytes() == (tmp_path / "a.png").read_bytes()
    assert first.frames == again.frames


def test_a_sheet_of_every_node_and_an_animation_of_one(
    office: dict[str, Any], tmp_path: Path
) -> None:
    from PIL import Image

    sheet = draw(office, tmp_path / "sheet.png", sheet=True, t=2)
    assert [f["node"] for f in sheet.frames] == list(NODES) or sorted(
        f["node"] for f in sheet.frames
    ) == sorted(NODES)
    assert cv2.imread(str(tmp_path / "sheet.png")).shape[1] == 3 * 480 + 4 * 8
    for name in ("one.gif", "two.gif"):
        real2sim(
            "render",
            office["dom"],
            "--node",
            "desk_front",
            "--gif",
            "-o",
            tmp_path / name,
            cwd=office["root"],
        )
    assert (tmp_path / "one.gif").read_bytes() == (tmp_path / "two.gif").read_bytes()
    with Image.open(tmp_path / "one.gif") as gif:
        assert gif.n_frames == STEPS and gif.size[0] <= render.MAX_GIF_WIDTH


def test_an_agent_s_trajectory_from_evaluate_results(
    office: dict[str, Any], tmp_path: Path
) -> None:
    results = tmp_path / "results.json"
    real2sim(
        "evaluate",
        office["dom"],
        "--agents",
        "random",
        "--starts",
        "1",
        "--episodes",
        "1",
        "--trajectories",
        "-o",
        results,
        cwd=office["root"],
    )
    records = json.loads(results.read_text())["records"]
    index = next(i for i, r in enumerate(records) if r["scenario"] == "random")
    done = real2sim(
        "render",
        office["dom"],
        "--gif",
        "--results",
        results,
        "--record",
        index,
        "-o",
        tmp_path / "agent.gif",
        "--json",
        cwd=office["root"],
    )
    frames = json.loads(done.stdout)["frames"]
    assert [f["node"] for f in frames] == records[index]["trajectory"]
    for t, entry in enumerate(frames, start=1):
        assert [o["object"] for o in entry["objects"]] == dom_objects_at(office, entry["node"], t)
    other = next(i for i, r in enumerate(records) if r["scenario"] == "static")
    refused = real2sim(
        "render",
        office["dom"],
        "--gif",
        "--results",
        results,
        "--record",
        other,
        "-o",
        tmp_path / "x.gif",
        cwd=office["root"],
        check=False,
    )
    assert refused.returncode == 1 and "evaluated on another static DOM" in refused.stderr


# --------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--node", "desk_front", "--t", "99"], "--t 99: the DOM has timesteps 1 to 8."),
        (["--node", "nowhere"], "--node 'nowhere' is not a node of the DOM"),
        (["--node", "desk_front", "--gif", "-o", "x.jpg"], "is written to a .gif or .mp4 file"),
        (["--t", "2"], "name the node to draw (--node N), or give --sheet"),
        (["--sheet", "--results", "r.json", "--record", "0", "--gif"], "--sheet draws every"),
        (["--node", "desk_front", "--objects", "hat"], "--objects: hat not in this DOM"),
    ],
)
def test_options_that_do_not_fit_are_one_line(
    office: dict[str, Any], options: list[str], message: str
) -> None:
    done = real2sim("render", office["dom"], *options, cwd=office["root"], check=False)
    line = " ".join(done.stderr.split())
    assert done.returncode == 1 and message in line and "Traceback" not in done.stderr, line


def test_objects_without_a_picture_and_a_dom_of_elsewhere(
    office: dict[str, Any], tmp_path: Path
) -> None:
    # The DOM build made holds the paper's office objects; most have no picture anywhere.
    done = real2sim("render", "--node", "desk_front", cwd=office["root"], check=False)
    line = " ".join(done.stderr.split())
    assert done.returncode == 1, line
    assert "render: no picture of charger" in line and "--cutout PATH" in line
    assert "draw only the objects that have one: --objects" in line
    elsewhere = json.loads(office["dom"].read_text())
    elsewhere["inputs"][0]["sha256"] = "0" * 64
    stranger = tmp_path / "elsewhere.dom.json"
    stranger.write_text(json.dumps(elsewhere))
    with pytest.raises(InputError, match="not made from a revision of the workspace"):
        render.render(
            render.RenderConfig(output=tmp_path / "x.png", node="desk_front"),
            stranger,
            office["workspace"],
        )


# --------------------------------------------------------------------------- perception


def test_the_detector_on_every_node_object_and_view(
    office: dict[str, Any], yolo_model: Path
) -> None:
    seen = render.redetections(office["dom"], office["workspace"], model=str(yolo_model))
    views = {
        node["id"]: [i["path"] for i in node["images"] if not i.get("synthetic")]
        for node in office["document"]["graph"]["nodes"]
    }
    assert {node for node, _, _ in seen} <= set(views)
    assert all(view in views[node] for node, _, view in seen)
    assert {name for _, name, _ in seen} == {"mug", "bottle"}
    rate = sum(s.detected for k, s in seen.items() if k[1] == "bottle") / sum(
        1 for k in seen if k[1] == "bottle"
    )
    print(f"bottle composites re-detected: {rate:.0%} of {len(seen)} (node, object, view)")
    cached = sorted((office["workspace"].root / render.PERCEPTION_DIRNAME).glob("*.json"))
    assert len(cached) == len(seen)
    again = render.redetections(office["dom"], office["workspace"], model=str(yolo_model))
    assert again == seen
    assert sorted((office["workspace"].root / render.PERCEPTION_DIRNAME).glob("*.json")) == cached
    for entry in seen.values():
        assert entry.detected == (entry.iou >= render.MATCH_IOU)
    documents.read_document(office["dom"], expected="dom")


def test_an_mp4_needs_imageio_and_says_so(office: dict[str, Any], tmp_path: Path) -> None:
    import importlib.util

    target = tmp_path / "desk_front.mp4"
    done = real2sim(
        "render", office["dom"], "--node", "desk_front", "--mp4", "-o", target,
        cwd=office["root"], check=False,
    )  # fmt: skip
    if importlib.util.find_spec("imageio") is None:
        line = " ".join(done.stderr.split())
        assert done.returncode == 1 and "--mp4 needs imageio with ffmpeg" in line, line
        assert not target.exists()
    else:
        import imageio.v3 as iio

        assert done.returncode == 0, done.stderr
        frames = iio.imread(target, plugin="pyav" if importlib.util.find_spec("av") else None)
        assert len(frames) == STEPS and frames.shape[-1] == 3  # t = 1..T, RGB
