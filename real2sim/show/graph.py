"""``real2sim show``: draw a scene graph or a DOM at one (episode, timestep) as an image.

Nodes are drawn where they are (top-down) when every node has a position, else on a seeded
spring layout (networkx's below 500 nodes, a numpy one above); they are coloured by room. For
a DOM, a ring on a node marks the portable objects there (bigger for more objects) and a label
names them. The output is deterministic: the same document and arguments give the same file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from real2sim import documents
from real2sim.errors import DocumentError, InputError
from real2sim.rooms import ROOMS
from real2sim.show.save import DPI, FIGURE_SIZE, image_format_of, save_figure

if TYPE_CHECKING:
    import networkx as nx
    from matplotlib.axes import Axes
    from matplotlib.backend_bases import RendererBase

# Node id -> (horizontal, vertical, height) in drawing coordinates.
Positions = dict[str, tuple[float, float, float]]


# One colour per room, in ROOMS order; colour-blind-friendly Tableau hues, none of them grey so
# that grey can mean "no room".
ROOM_COLOURS: dict[str, str] = dict(
    zip(
        ROOMS,
        (
            "#4e79a7",  # Bedroom: blue
            "#9c755f",  # Garage: brown
            "#f28e2b",  # Dining: orange
            "#b07aa1",  # Office: purple
            "#76b7b2",  # Bathroom: teal
            "#e15759",  # Kitchen: red
            "#edc948",  # Lounge: yellow
            "#ff9da7",  # Gym: pink
            "#59a14f",  # Outdoor: green
            "#1f3a68",  # Recreation: navy
        ),
        strict=True,
    )
)
NO_ROOM_COLOUR = "#c4c4c4"

# The two coordinates seen from above, for each up axis: (index, sign) for the horizontal and the
# vertical image axis. Chosen so that horizontal x vertical = up: the view is never mirrored.
UP_AXIS_PLANES: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "x": ((1, 1), (2, 1)),
    "-x": ((1, 1), (2, -1)),
    "y": ((0, 1), (2, -1)),
    "-y": ((0, 1), (2, 1)),
    "z": ((0, 1), (1, 1)),
    "-z": ((0, 1), (1, -1)),
}
_AXIS_NAMES = "xyz"


# Object labels: at most this many names, then "+N".
LABEL_NAMES = 2
# Node ids are written beside nodes only for small graphs with short ids (not MP3D's 32 hex).
NODE_ID_MAX_NODES = 30
NODE_ID_MAX_LENGTH = 20

# From this many nodes networkx's spring layout needs scipy; show lays them out itself.
SPRING_LAYOUT_MAX_NODES = 500
_LAYOUT_BLOCK = 256  # nodes whose repulsion is summed at once
_LAYOUT_WORK = 100_000_000  # node pairs over all iterations: seconds of numpy


def draw(document: Mapping[str, Any], output: Path, *, episode: int = 1, timestep: int = 1) -> Path:
    """Draw ``document``'s graph (and, for a DOM, its objects at ``episode``, ``timestep``).

    ``episode`` and ``timestep`` count from 1 and are ignored for a scene graph. Writes
    ``output`` atomically (.png, .svg or .pdf) and returns it.
    """
    output = Path(output)
    image_format = image_format_of(output)
    if "graph" not in document:
        raise InputError(
            f"a {document.get('format')} document has no graph to draw; show draws scene-graph "
            "and DOM documents (make one with 'real2sim import-mp3d' or 'real2sim domify')."
        )
    graph = documents.graph_of(document)
    is_dom = documents.kind_of(document) == "dom"
    occupants = objects_at(document, episode, timestep) if is_dom else {}
    positions, axis_labels = node_positions(graph)

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # A bare Figure on an Agg canvas, not pyplot: nothing global (backend, figure registry)
    # changes, so drawing works headless and inside a caller's notebook alike.
    figure = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    _draw_graph(axes, graph, positions)
    _frame(axes, positions, axis_labels)
    rings = {node: _ring_area(len(names)) for node, names in occupants.items()}
    placer = _LabelPlacer(axes, canvas.get_renderer(), positions, rings)
    if _shows_node_ids(graph):
        for node in graph:
            placer.place_below(str(node), node)
    if is_dom:
        _draw_rings(axes, rings, positions)
        # Crowded nodes first: their labels are the widest and most worth a good place.
        for node in sorted(occupants, key=lambda node: (-len(occupants[node]), node)):
            placer.place_near(label_text(occupants[node]), node)
    _legend(axes, graph, is_dom)
    axes.set_title(_title(document, graph, episode, timestep), fontsize=11, loc="left")

    return save_figure(figure, output, image_format)


# --------------------------------------------------------------------------- data


def objects_at(document: Mapping[str, Any], episode: int, timestep: int) -> dict[str, list[str]]:
    """Node id -> the DOM's objects there at ``timestep`` of ``episode`` (both from 1)."""
    episodes = document["episodes"]
    steps = int(document["steps"])
    if not 1 <= episode <= len(episodes):
        raise InputError(
            f"--episode {episode} is out of range: this DOM has episodes 1..{len(episodes)}."
        )
    if not 1 <= timestep <= steps:
        raise InputError(
            f"--timestep {timestep} is out of range: this DOM has timesteps 1..{steps}."
        )
    found: dict[str, list[str]] = {}
    for name, path in episodes[episode - 1]["paths"].items():
        found.setdefault(path[timestep - 1], []).append(name)
    return found


def node_positions(graph: nx.Graph) -> tuple[Positions, tuple[str, str]]:
    """Where to draw each node: (horizontal, vertical, height) and the two axis labels.

    Top-down from the nodes' ``position`` when every node has one (dropping the axis that
    ``graph.graph["up_axis"]`` names, z by default); otherwise a spring layout (seed 0:
    networkx's, or from SPRING_LAYOUT_MAX_NODES nodes on, _force_layout, which needs no scipy),
    whose axes mean nothing, so their labels are empty. Height orders drawing so upper floors lie on
    top.
    """
    import networkx as nx

    if len(graph) and all(graph.nodes[node].get("position") is not None for node in graph):
        up_axis = str(graph.graph.get("up_axis") or "z").strip().lower().removeprefix("+")
        if up_axis not in UP_AXIS_PLANES:
            raise DocumentError(
                f"graph.graph.up_axis is {graph.graph.get('up_axis')!r}; expected one of "
                f"{', '.join(UP_AXIS_PLANES)}. Fix the graph's up_axis attribute."
            )
        (h_index, h_sign), (v_index, v_sign) = UP_AXIS_PLANES[up_axis]
        up_index = 3 - h_index - v_index
        up_sign = -1 if up_axis.startswith("-") else 1
        unit = graph.graph.get("distance_unit")
        labels = tuple(
            ("-" if sign < 0 else "") + _AXIS_NAMES[index] + (f" ({unit})" if unit else "")
            for index, sign in ((h_index, h_sign), (v_index, v_sign))
        )
        positions = {
            node: (
                h_sign * float(graph.nodes[node]["position"][h_index]),
                v_sign * float(graph.nodes[node]["position"][v_index]),
                up_sign * float(graph.nodes[node]["position"][up_index]),
            )
            for node in graph
        }
        return positions, (labels[0], labels[1])
    if len(graph) >= SPRING_LAYOUT_MAX_NODES:
        layout = _force_layout(graph)
    else:
        layout = nx.spring_layout(graph, seed=0, weight=None) if len(graph) else {}
    return {node: (float(xy[0]), float(xy[1]), 0.0) for node, xy in layout.items()}, ("", "")


def _force_layout(graph: nx.Graph, seed: int = 0) -> dict[Any, Any]:
    """A seeded Fruchterman-Reingold layout in numpy alone, for graphs that networkx would lay
    out with scipy (500 nodes and more; scipy is not a dependency of real2sim).

    Repulsion is summed a block of nodes at a time, so memory stays a few MB; iterations
    shrink for big graphs so that a layout takes seconds, not minutes.
    """
    import numpy as np

    nodes = list(graph)
    count = len(nodes)
    index = {node: i for i, node in enumerate(nodes)}
    edges = np.array([(index[a], index[b]) for a, b in graph.edges() if a != b], dtype=np.int64)
    edges = edges.reshape(-1, 2)
    positions = np.random.default_rng(seed).random((count, 2), dtype=np.float32)
    ideal = 1.0 / np.sqrt(count)  # the distance between neighbours that forces balance
    iterations = int(np.clip(_LAYOUT_WORK // count**2, 3, 150))
    step = 0.1  # the largest move, cooling linearly to nothing
    for iteration in range(iterations):
        move = np.zeros_like(positions)
        for start in range(0, count, _LAYOUT_BLOCK):
            block = positions[start : start + _LAYOUT_BLOCK]
            delta = block[:, None, :] - positions[None, :, :]
            squared = np.maximum(np.einsum("ijk,ijk->ij", delta, delta), 1e-4)
            move[start : start + _LAYOUT_BLOCK] = np.einsum("ijk,ij->ik", delta, ideal**2 / squared)
        pull = positions[edges[:, 0]] - positions[edges[:, 1]]
        pull *= np.linalg.norm(pull, axis=-1, keepdims=True) / ideal
        np.add.at(move, edges[:, 0], -pull)
        np.add.at(move, edges[:, 1], pull)
        length = np.maximum(np.linalg.norm(move, axis=-1, keepdims=True), 0.01)
        positions += move * (step * (1 - iteration / iterations) / length)
    positions -= positions.mean(axis=0)
    positions /= max(float(np.abs(positions).max()), 1e-12)
    return dict(zip(nodes, positions, strict=True))


def _shows_node_ids(graph: nx.Graph) -> bool:
    return len(graph) <= NODE_ID_MAX_NODES and all(
        len(str(node)) <= NODE_ID_MAX_LENGTH for node in graph
    )


def label_text(names: Sequence[str]) -> str:
    """A short label for the objects at one node: "mug", "mug, phone", "mug, phone +3"."""
    shown = ", ".join(names[:LABEL_NAMES])
    hidden = len(names) - LABEL_NAMES
    return f"{shown} +{hidden}" if hidden > 0 else shown


# --------------------------------------------------------------------------- drawing


def _node_size_for(count: int) -> float:
    """Node marker area (points^2): big for a handful of nodes, still visible for hundreds."""
    return max(10.0, min(80.0, 4000.0 / max(count, 1)))


def _draw_graph(axes: Axes, graph: nx.Graph, positions: Positions) -> None:
    from matplotlib.collections import LineCollection

    segments = [[positions[a][:2], positions[b][:2]] for a, b in graph.edges()]
    axes.add_collection(
        LineCollection(segments, colors="#9a9a9a", linewidths=0.6, alpha=0.7, zorder=1)
    )
    # Lowest first, so where floors overlap from above the upper floor stays visible.
    order = sorted(graph, key=lambda node: positions[node][2])
    if order:
        axes.scatter(
            [positions[node][0] for node in order],
            [positions[node][1] for node in order],
            s=_node_size_for(len(graph)),
            c=[ROOM_COLOURS.get(graph.nodes[node].get("room"), NO_ROOM_COLOUR) for node in order],
            edgecolors="white",
            linewidths=0.4,
            zorder=2,
        )


def _frame(
    axes: Axes,
    positions: Positions,
    axis_labels: tuple[str, str],
) -> None:
    """Fix limits and aspect before labels are placed, since placement works in pixels."""
    if positions:
        xs = [xy[0] for xy in positions.values()]
        ys = [xy[1] for xy in positions.values()]
        margin = 0.06 * max(max(xs) - min(xs), max(ys) - min(ys), 1e-9)
        axes.set_xlim(min(xs) - margin, max(xs) + margin)
        axes.set_ylim(min(ys) - margin, max(ys) + margin)
    if any(axis_labels):
        # Real coordinates: a metre is a metre both ways.
        axes.set_aspect("equal", adjustable="box")
        axes.set_xlabel(axis_labels[0])
        axes.set_ylabel(axis_labels[1])
        axes.tick_params(labelsize=8)
        axes.grid(True, color="#eeeeee", linewidth=0.5, zorder=0)
        axes.set_axisbelow(True)
    else:
        # A layout's coordinates mean nothing: fill the figure, hide the ticks.
        axes.set_xticks([])
        axes.set_yticks([])
    for spine in axes.spines.values():
        spine.set_color("#cccccc")
    axes.apply_aspect()


def _ring_area(count: int) -> float:
    """Marker area (points^2) of the ring around a node holding ``count`` objects."""
    return 70.0 + 45.0 * (count - 1)


def _draw_rings(
    axes: Axes,
    rings: Mapping[str, float],
    positions: Positions,
) -> None:
    nodes = sorted(rings)
    if nodes:
        axes.scatter(
            [positions[node][0] for node in nodes],
            [positions[node][1] for node in nodes],
            s=[rings[node] for node in nodes],
            facecolors="none",
            edgecolors="#111111",
            linewidths=1.3,
            zorder=4,
        )


# Label offsets tried around a node, nearest first: right, left, above, below, the diagonals;
# then the same further out (with a leader line).
_DIRECTIONS: tuple[tuple[int, int], ...] = (
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
)
_GAPS: tuple[float, ...] = (4.0, 14.0, 26.0, 40.0, 58.0)  # points beyond the ring
_LABEL_FONT_SIZE = 7.5
_NODE_ID_FONT_SIZE = 7.0


class _Spot(NamedTuple):
    """Where a label goes: its offset (points) along direction (dx, dy), and its pixel box."""

    offset: float
    dx: int
    dy: int
    box: tuple[float, float, float, float]


class _LabelPlacer:
    """Greedy label placement in pixels: each label takes the nearest free spot.

    Hard obstacles (labels already placed, object rings, the outside of the axes) are never
    covered when any spot avoids them; among free spots at the same distance, the one covering
    the fewest graph nodes wins.
    """

    def __init__(
        self,
        axes: Axes,
        renderer: RendererBase,
        positions: Positions,
        rings: Mapping[str, float],
    ) -> None:
        import numpy as np

        self._axes = axes
        self._renderer = renderer
        self._pixels_per_point = DPI / 72.0
        self._anchor = {
            node: tuple(axes.transData.transform(xy[:2])) for node, xy in positions.items()
        }
        frame = axes.get_window_extent(renderer)
        self._frame = (frame.x0, frame.y0, frame.x1, frame.y1)
        self._ring_radius = {
            node: 0.5 * area**0.5 * self._pixels_per_point for node, area in rings.items()
        }
        self._hard: list[tuple[float, float, float, float]] = [
            self._square(node, radius) for node, radius in self._ring_radius.items()
        ]
        node_radius = 0.5 * _node_size_for(len(positions)) ** 0.5 * self._pixels_per_point
        centres = np.array(list(self._anchor.values()), dtype=float).reshape(-1, 2)
        self._nodes = np.hstack([centres - node_radius, centres + node_radius])

    def _square(self, node: str, radius: float) -> tuple[float, float, float, float]:
        x, y = self._anchor[node]
        return (x - radius, y - radius, x + radius, y + radius)

    def _text_size(self, text: str, font_size: float) -> tuple[float, float]:
        from matplotlib.text import Text

        probe = Text(0, 0, text, fontsize=font_size, figure=self._axes.figure)
        extent = probe.get_window_extent(self._renderer)
        return extent.width, extent.height

    def place_below(self, text: str, node: str) -> None:
        """A node id, centred under its node (and under its ring, if it has one)."""
        gap = self._ring_radius.get(node, 0.0) / self._pixels_per_point + 5.0
        width, height = self._text_size(text, _NODE_ID_FONT_SIZE)
        x, y = self._anchor[node]
        top = y - gap * self._pixels_per_point
        self._hard.append((x - width / 2, top - height, x + width / 2, top))
        self._axes.annotate(
            text,
            self._data(node),
            xytext=(0, -gap),
            textcoords="offset points",
            ha="center",
            va="top",
            fontsize=_NODE_ID_FONT_SIZE,
            color="#555555",
            zorder=3,
        )

    def place_near(self, text: str, node: str) -> None:
        """An object label beside ``node`` at the nearest spot that covers no other label."""
        width, height = self._text_size(text, _LABEL_FONT_SIZE)
        # The white box around the text: 0.2 em on each side (boxstyle pad), plus a pixel.
        pad = 0.2 * _LABEL_FONT_SIZE * self._pixels_per_point + 1.0
        x, y = self._anchor[node]
        ring = self._ring_radius.get(node, 0.0) / self._pixels_per_point
        spots: list[tuple[tuple[float, int, int, int], _Spot]] = []
        for order, (gap, (dx, dy)) in enumerate(
            (gap, direction) for gap in _GAPS for direction in _DIRECTIONS
        ):
            # Diagonal spots at the same distance sit on the circle, not the square's corner.
            offset = (ring + gap) * (0.7071 if dx and dy else 1.0)
            x0 = x + dx * offset * self._pixels_per_point - width / 2 * (1 - dx)
            y0 = y + dy * offset * self._pixels_per_point - height / 2 * (1 - dy)
            box = (x0 - pad, y0 - pad, x0 + width + pad, y0 + height + pad)
            hard = self._hard_overlap(box)
            # Free spots rank by distance, then by the graph nodes they hide; where no spot is
            # free, the least overlap wins. ``order`` breaks ties, so spots are never compared.
            distance_rank = _GAPS.index(gap) if hard == 0 else 0
            rank = (hard, distance_rank, self._node_overlap(box), order)
            spots.append((rank, _Spot(offset, dx, dy, box)))
        offset, dx, dy, box = min(spots)[1]
        self._hard.append(box)
        leader = offset > ring + _GAPS[0] + 1e-9
        self._axes.annotate(
            text,
            self._data(node),
            xytext=(dx * offset, dy * offset),
            textcoords="offset points",
            ha={1: "left", 0: "center", -1: "right"}[dx],
            va={1: "bottom", 0: "center", -1: "top"}[dy],
            fontsize=_LABEL_FONT_SIZE,
            zorder=6,
            bbox={
                "boxstyle": "round,pad=0.2",
                "fc": "white",
                "ec": "#888888",
                "lw": 0.5,
                "alpha": 0.9,
            },
            arrowprops={
                "arrowstyle": "-",
                "color": "#555555",
                "lw": 0.6,
                "shrinkA": 0,
                "shrinkB": ring * 0.5,
            }
            if leader
            else None,
        )

    def _data(self, node: str) -> tuple[float, float]:
        x, y = self._axes.transData.inverted().transform(self._anchor[node])
        return float(x), float(y)

    def _hard_overlap(self, box: tuple[float, float, float, float]) -> float:
        area = sum(_overlap_area(box, other) for other in self._hard)
        # What sticks out of the axes would be cut off or run into the legend.
        return area + _area(box) - _overlap_area(box, self._frame)

    def _node_overlap(self, box: tuple[float, float, float, float]) -> int:
        nodes = self._nodes
        covered = (
            (nodes[:, 0] < box[2])
            & (nodes[:, 2] > box[0])
            & (nodes[:, 1] < box[3])
            & (nodes[:, 3] > box[1])
        )
        return int(covered.sum())


def _area(box: tuple[float, float, float, float]) -> float:
    return max(box[2] - box[0], 0.0) * max(box[3] - box[1], 0.0)


def _overlap_area(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> float:
    width = min(a[2], b[2]) - max(a[0], b[0])
    height = min(a[3], b[3]) - max(a[1], b[1])
    return width * height if width > 0 and height > 0 else 0.0


def _legend(axes: Axes, graph: nx.Graph, is_dom: bool) -> None:
    from matplotlib.lines import Line2D

    present = {graph.nodes[node].get("room") for node in graph}
    handles = [
        Line2D([], [], ls="", marker="o", ms=7, mfc=ROOM_COLOURS[room], mec="white", label=room)
        for room in ROOMS
        if room in present
    ]
    if present - set(ROOMS):
        handles.append(
            Line2D(
                [], [], ls="", marker="o", ms=7, mfc=NO_ROOM_COLOUR, mec="white", label="no room"
            )
        )
    if is_dom:
        handles.append(
            Line2D(
                [],
                [],
                ls="",
                marker="o",
                ms=10,
                mfc="none",
                mec="#111111",
                mew=1.3,
                label="portable objects\n(bigger = more)",
            )
        )
    if handles:
        axes.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            frameon=False,
            fontsize=9,
        )


def _title(document: Mapping[str, Any], graph: nx.Graph, episode: int, timestep: int) -> str:
    name = graph.graph.get("name") or "(unnamed graph)"
    size = f"{graph.number_of_nodes()} nodes, {graph.number_of_edges()} edges"
    if documents.kind_of(document) != "dom":
        return f"{name}: scene graph, {size}"
    scenario = (document.get("params") or {}).get("scenario", "?")
    return (
        f"{name}: {scenario} DOM, episode {episode} of {len(document['episodes'])}, "
        f"timestep {timestep} of {document['steps']}  ({size})"
    )
