"""A pose-recovery graph from above over its COLMAP point cloud (``real2sim show --points``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from real2sim import documents
from real2sim.errors import InputError
from real2sim.show.graph import NO_ROOM_COLOUR, NODE_ID_MAX_NODES, ROOM_COLOURS
from real2sim.show.save import DPI, FIGURE_SIZE, image_format_of, save_figure

if TYPE_CHECKING:
    import networkx as nx
    import numpy as np
    from matplotlib.axes import Axes

# An edge's (colour, line style, legend label), by its origin; other origins are the manifest's.
EdgeStyle = tuple[str, Literal["-", ":", "--"], str]
EDGE_STYLES: dict[str, EdgeStyle] = {
    "covisibility": ("#4a4a4a", "-", "covisibility edge"),
    "bridge": ("#f28e2b", ":", "bridging edge"),
}
OTHER_EDGE_STYLE: EdgeStyle = ("#4e79a7", "--", "manifest / earlier edge")
CAMERA_COLOUR = "#333333"
UNPLACED_COLOUR = "#b00020"


def draw_top_down(
    graph_data: Mapping[str, Any],
    model_dir: Path,
    output: Path,
    *,
    max_points: int = 40000,
) -> Path:
    """The graph seen from above (z up) over the model's point cloud: points in their colours,
    camera centres, edges by origin (covisibility solid, manifest dashed, bridge dotted
    orange), nodes by room, and the unplaced nodes named in a corner. ``graph_data`` is
    :attr:`real2sim.poses.PosesResult.graph_data` or a scene graph's ``graph`` made by
    :func:`real2sim.poses.run`. Writes ``output`` (.png, .svg, .pdf) atomically and returns it."""
    # real2sim.poses re-exports this function, so it is imported here, not at the top: either
    # package can then be imported first.
    from real2sim.poses.export import model_points

    output = Path(output)
    image_format = image_format_of(output)
    graph = documents.graph_from_data(graph_data)
    frame = graph.graph.get("position_frame")
    if frame is None:
        raise InputError(
            "this graph has no position_frame: it was not made by pose recovery. Run "
            "'real2sim poses' first, or draw it with 'real2sim show'."
        )
    points, colours = model_points(model_dir, frame)
    if len(points) > max_points:
        step = math.ceil(len(points) / max_points)  # every step-th point: deterministic
        points, colours = points[::step], colours[::step]
    cameras = _camera_centres(model_dir, frame)
    positions = {
        str(node): attributes["position"]
        for node, attributes in graph.nodes(data=True)
        if attributes.get("position") is not None
    }

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    _draw_points(axes, points, colours, anchors=[*positions.values(), *cameras.tolist()])
    if len(cameras):
        axes.scatter(cameras[:, 0], cameras[:, 1], s=3, c=CAMERA_COLOUR, zorder=1)
    shown_styles = _draw_edges(axes, graph, positions)
    _draw_nodes(axes, graph, positions)
    _name_unplaced(axes, graph, positions)
    _legend(axes, shown_styles)
    axes.set_aspect("equal", adjustable="box")
    unit = graph.graph.get("distance_unit") or ""
    axes.set_xlabel(f"x ({unit})")
    axes.set_ylabel(f"y ({unit})")
    axes.tick_params(labelsize=8)
    axes.set_title(_title(graph, placed=len(positions)), fontsize=10, loc="left")
    return save_figure(figure, output, image_format, dpi=DPI)


def _camera_centres(model_dir: Path, frame: Mapping[str, Any]) -> np.ndarray:
    """The centres of the model's registered cameras (N x 3), in the position ``frame``."""
    import numpy as np

    from real2sim.poses.colmap import read_model
    from real2sim.poses.geometry import in_position_frame

    model = read_model(model_dir)
    centres = np.array(
        [image.projection_center() for image in model.images.values() if image.has_pose], float
    ).reshape(-1, 3)
    return in_position_frame(centres, frame)


def _draw_points(axes: Axes, points: np.ndarray, colours: np.ndarray, anchors: list[Any]) -> None:
    """The point cloud in its colours, the view framed on its bulk and on the ``anchors``."""
    import numpy as np

    if not len(points):
        return
    anchor_points = np.array(anchors, float).reshape(-1, 3)
    # Stray points far out would shrink the picture; frame the bulk and the cameras.
    low = np.percentile(points[:, :2], 2, axis=0)
    high = np.percentile(points[:, :2], 98, axis=0)
    if len(anchor_points):
        low = np.minimum(low, anchor_points[:, :2].min(axis=0))
        high = np.maximum(high, anchor_points[:, :2].max(axis=0))
    axes.scatter(
        points[:, 0],
        points[:, 1],
        s=1.5,
        c=colours / 255.0,
        alpha=0.5,
        linewidths=0,
        zorder=0,
        rasterized=True,
    )
    margin = 0.05 * float(max(high - low)) or 1.0
    axes.set_xlim(low[0] - margin, high[0] + margin)
    axes.set_ylim(low[1] - margin, high[1] + margin)


def _draw_edges(axes: Axes, graph: nx.Graph, positions: Mapping[str, Any]) -> set[str]:
    """The edges between placed nodes, styled by origin; the legend labels of the styles used."""
    shown_styles = set()
    for a, b, data in graph.edges(data=True):
        if a in positions and b in positions:
            colour, line, label = EDGE_STYLES.get(str(data.get("origin")), OTHER_EDGE_STYLE)
            shown_styles.add(label)
            axes.plot(
                [positions[a][0], positions[b][0]],
                [positions[a][1], positions[b][1]],
                color=colour,
                linestyle=line,
                linewidth=1.2,
                zorder=2,
            )
    return shown_styles


def _draw_nodes(axes: Axes, graph: nx.Graph, positions: Mapping[str, Any]) -> None:
    """The placed nodes coloured by room, named below when there are few of them."""
    nodes = sorted(positions)
    if not nodes:
        return
    axes.scatter(
        [positions[n][0] for n in nodes],
        [positions[n][1] for n in nodes],
        s=70,
        c=[ROOM_COLOURS.get(graph.nodes[n].get("room"), NO_ROOM_COLOUR) for n in nodes],
        edgecolors="black",
        linewidths=0.8,
        zorder=3,
    )
    if len(nodes) <= NODE_ID_MAX_NODES:
        for node in nodes:
            axes.annotate(
                node,
                positions[node][:2],
                xytext=(0, -9),
                textcoords="offset points",
                ha="center",
                va="top",
                fontsize=7,
                color="#222222",
                zorder=4,
            )


def _name_unplaced(axes: Axes, graph: nx.Graph, positions: Mapping[str, Any]) -> None:
    """The nodes without a position, named in the top left corner (the first 8, then +N)."""
    unplaced = sorted(str(node) for node in graph if str(node) not in positions)
    if not unplaced:
        return
    shown = ", ".join(unplaced[:8]) + (f" +{len(unplaced) - 8}" if len(unplaced) > 8 else "")
    axes.text(
        0.01,
        0.99,
        f"not placed (no registered photo): {shown}",
        transform=axes.transAxes,
        ha="left",
        va="top",
        fontsize=8,
        color=UNPLACED_COLOUR,
        bbox={"fc": "white", "ec": UNPLACED_COLOUR, "lw": 0.5, "alpha": 0.9},
    )


def _legend(axes: Axes, shown_styles: set[str]) -> None:
    """Camera centres and the edge styles that were drawn."""
    from matplotlib.lines import Line2D

    camera = Line2D([], [], ls="", marker="o", ms=3, color=CAMERA_COLOUR, label="camera centres")
    handles = [camera] + [
        Line2D([], [], color=colour, linestyle=line, label=label)
        for colour, line, label in (*EDGE_STYLES.values(), OTHER_EDGE_STYLE)
        if label in shown_styles
    ]
    axes.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)


def _title(graph: nx.Graph, placed: int) -> str:
    recovery = graph.graph.get("pose_recovery") or {}
    return (
        f"{graph.graph.get('name') or 'scene'}: top-down (z up), "
        f"{recovery.get('registered', '?')} of {recovery.get('total', '?')} photos registered, "
        f"{placed} of {len(graph)} nodes placed"
    )
