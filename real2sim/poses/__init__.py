"""Pose recovery: a capture's photos -> camera poses (pycolmap), node positions, covisibility edges.

:func:`run` reconstructs the working copies of a capture with pycolmap (SIFT features, exhaustive
or sequential matching, incremental, global or hierarchical mapping), keeps the largest model,
and turns it into a new scene graph: each node placed at the mean of its registered camera
centres, nodes linked where their photos see enough of the same 3D points, the graph made
connected by the shortest bridging links. It reports, per node, how many photos were
registered, and says what to try when few were.

Conventions (written into every document this package makes, see docs/poses.md):

- COLMAP's ``cam_from_world`` (R, t) maps model coordinates into the camera:
  ``x_cam = R @ x_model + t``; the camera centre is ``C = -R^T t``.
- Camera axes are OpenCV's (x right, y down, z forward); ``camera_to_world`` is the 4x4 inverse
  of ``cam_from_world``, expressed in the *position frame*.
- The position frame is the model frame rotated so that the estimated up direction is +z, then
  scaled to metres when the capture gives a known distance: ``p = scale * R_up @ x_model``.
  Graph ``position`` values, ``camera_to_world`` and the exports are all in that frame.
- Distances are in ``distance_unit``: ``"m"`` with a known distance, else ``"colmap"``.

COLMAP's own log goes to ``colmap.log`` in the work folder, never to the terminal. pycolmap is
imported inside the functions that need it, so importing this package stays cheap.

- :mod:`~real2sim.poses.stage`: ``PosesConfig``, ``PosesResult``, :func:`run`, the poses document
- :mod:`~real2sim.poses.cameras`: the photos and their camera groups (EXIF focal prior)
- :mod:`~real2sim.poses.colmap`: driving pycolmap, its log, the files of the work folder
- :mod:`~real2sim.poses.state`: the reconstruction state cache (``real2sim/poses-state``)
- :mod:`~real2sim.poses.geometry`: the conventions above, the up direction, the position frame
- :mod:`~real2sim.poses.graph`: node positions, covisibility, bridges, the metric scale
- :mod:`~real2sim.poses.report`: registration per node, camera and photo, and the warnings
- :mod:`~real2sim.poses.export`: the model's points (PLY) and transforms.json
- :func:`draw_top_down` lives in :mod:`real2sim.show.points`
"""

from __future__ import annotations

from real2sim.errors import PoseError
from real2sim.poses.cameras import CAMERA_MODEL
from real2sim.poses.cameras import _camera_groups as _camera_groups
from real2sim.poses.cameras import _group_label as _group_label
from real2sim.poses.cameras import _Photo as _Photo
from real2sim.poses.colmap import (
    DATABASE_NAME,
    LOG_NAME,
    MODEL_DIRNAME,
    SPARSE_DIRNAME,
    STAGING_DIRNAME,
    STATE_NAME,
    Phase,
    Progress,
    min_model_size,
    model_folder,
)
from real2sim.poses.colmap import _colmap_log as _colmap_log
from real2sim.poses.colmap import _no_model_message as _no_model_message
from real2sim.poses.export import model_points, write_ply, write_transforms
from real2sim.poses.geometry import (
    CONVENTIONS,
    camera_centre,
    camera_to_world,
    estimate_up,
    opencv_to_opengl,
    rotation_between,
)
from real2sim.poses.graph import NEARBY_FACTOR, build_pose_graph, nearby_limit
from real2sim.poses.report import LIKELY_CAUSES, LOUD_REGISTERED, WARN_REGISTERED, WHAT_TO_TRY
from real2sim.poses.report import _node_report as _node_report
from real2sim.poses.report import _report_warnings as _report_warnings
from real2sim.poses.stage import (
    CAMERA_MODES,
    MAPPERS,
    MATCHERS,
    CameraMode,
    Mapper,
    Matcher,
    PosesConfig,
    PosesResult,
    PosesStage,
    config_params,
    poses_document,
    run,
)
from real2sim.poses.state import STATE_FORMAT
from real2sim.show.points import draw_top_down

# The public names; the private ones imported "as" themselves above are those the tests call
# through the package (poses._node_report, poses._Photo, ...).
__all__ = [
    "CAMERA_MODEL",
    "CAMERA_MODES",
    "CONVENTIONS",
    "DATABASE_NAME",
    "LIKELY_CAUSES",
    "LOG_NAME",
    "LOUD_REGISTERED",
    "MAPPERS",
    "MATCHERS",
    "MODEL_DIRNAME",
    "NEARBY_FACTOR",
    "SPARSE_DIRNAME",
    "STAGING_DIRNAME",
    "STATE_FORMAT",
    "STATE_NAME",
    "WARN_REGISTERED",
    "WHAT_TO_TRY",
    "CameraMode",
    "Mapper",
    "Matcher",
    "Phase",
    "PoseError",
    "PosesConfig",
    "PosesResult",
    "PosesStage",
    "Progress",
    "build_pose_graph",
    "camera_centre",
    "camera_to_world",
    "config_params",
    "draw_top_down",
    "estimate_up",
    "min_model_size",
    "model_folder",
    "model_points",
    "nearby_limit",
    "opencv_to_opengl",
    "poses_document",
    "rotation_between",
    "run",
    "write_ply",
    "write_transforms",
]
