"""Portable-object compositing: paste an object into a capture's photos, with labels and views.

The paper builds its real-world DOMs by pasting the portable targets into the photos of the
place, so that agents see first-person views with the object in place (Figures "Real World
Transfer" and "DOM Construction"). :func:`run` does that for a tagged scene graph:

1. **The object** comes from, in this order: ``CompositeConfig.cutout`` (an RGBA PNG, or a
   photo of the object segmented with OpenCV GrabCut from ``box`` or the whole frame); else
   the asset folder ``<assets_dir>/<object>/*.png``; else the capture itself: the views where
   YOLO detected the object's class, cropped and segmented with GrabCut from the detection box.
2. **Where it goes**: into the nodes its DOM (or its rooms) can put it at; in each of their
   photos, on a support it can rest on: a detected support of its class table
   (:data:`SUPPORT_PREFERENCES`: a table's top band, a sink's rim, ...), else, with poses, a
   level plane fitted with RANSAC to the points the photo sees (a desk top, the floor); a
   photo with neither is skipped and counted (the lower part of the image only with
   ``anywhere``); never over another detection, never across the support's edge. Its size
   comes from its real size (:data:`OBJECT_SIZES`) at the depth of its base (poses), else
   against the support's (:data:`SUPPORT_SURFACES`), else from the capture or the camera's
   focal length; a cutout enlarged more than 2x is warned about, more than 4x refused.
3. **How it looks**: brightness and colour moved toward the target region's LAB statistics,
   the photo's blur (per axis) and noise given to it, feathered alpha edges, alpha or Poisson
   blending (``cv2.seamlessClone``), a soft contact shadow, at the resolution of the original
   photo (or of the working copy).
4. **What is written** to ``output_dir``: ``images/*.png``, YOLO labels ``labels/*.txt`` with
   ``data.yaml``/``train.txt``/``val.txt`` (ultralytics trains from it), ``coco.json``, and
   ``composites.json`` (a ``real2sim/composites`` document recording every composite's object,
   node, box and source). The new scene graph lists the composites as views of their nodes
   (``synthetic: true``).

Same inputs and seed give byte-identical files. OpenCV and numpy are imported inside the
functions that use them, so importing this package stays cheap. See docs/composite.md.

- :mod:`~real2sim.composite.config`: ``CompositeConfig`` and its checks
- :mod:`~real2sim.composite.objects`: object classes, real sizes, support surfaces
- :mod:`~real2sim.composite.boxes`: box overlap and rounding
- :mod:`~real2sim.composite.views`: the nodes' real views and their pixels
- :mod:`~real2sim.composite.segment`: GrabCut and alpha cutouts
- :mod:`~real2sim.composite.cutouts`: the object's pictures, from the three sources
- :mod:`~real2sim.composite.scene`: the views' cameras and points, metres per model unit
- :mod:`~real2sim.composite.planes`: levelling the scene, a view's support plane
- :mod:`~real2sim.composite.placement`: supports, sizes, a free place on them
- :mod:`~real2sim.composite.transform`: the cutout flipped, rotated and scaled
- :mod:`~real2sim.composite.look`: a picture's blur and noise, given to the object
- :mod:`~real2sim.composite.appearance`: colour matching, feathering, shadow, blending
- :mod:`~real2sim.composite.layers`: one object as a layer over one view
- :mod:`~real2sim.composite.nodes`: the nodes an object goes to
- :mod:`~real2sim.composite.compose`: the seeded loop over the nodes, the records
- :mod:`~real2sim.composite.dataset`: YOLO labels, data.yaml, COCO, stale files
- :mod:`~real2sim.composite.stage`: :func:`run` and the documents it writes
- the contact sheet, :func:`draw_contact_sheet`, is drawn by :mod:`real2sim.show.composites`
"""

from __future__ import annotations

from real2sim.composite.boxes import box_iou
from real2sim.composite.config import (
    BLENDS,
    RESOLUTIONS,
    Blend,
    CompositeConfig,
    Progress,
    Resolution,
    config_params,
)
from real2sim.composite.cutouts import CAPTURE_CUTOUTS, Cutout, asset_files
from real2sim.composite.dataset import COCO_NAME, DATA_YAML, yolo_label
from real2sim.composite.layers import (
    MAX_UPSCALE,
    UPSCALE_WARNING,
    Layer,
    Setting,
    apply_layer,
    make_layer,
)
from real2sim.composite.look import Look, estimate_look
from real2sim.composite.nodes import target_nodes
from real2sim.composite.objects import (
    DEFAULT_OBJECT_SIZE,
    DEFAULT_SUPPORTS,
    OBJECT_CLASSES,
    OBJECT_SIZES,
    SUPPORT_PREFERENCES,
    SUPPORT_SURFACES,
    SupportSurface,
    object_classes,
    supports_for,
)
from real2sim.composite.placement import (
    LOWER_PART,
    MIN_OBJECT_PIXELS,
    NOMINAL_FIELD_OF_VIEW,
    Placement,
)
from real2sim.composite.planes import MIN_PLANE_INLIERS, Plane, fit_view_plane
from real2sim.composite.scene import Scene, ViewCamera, load_scene
from real2sim.composite.segment import grabcut
from real2sim.composite.stage import (
    COMPOSITE,
    KIND,
    RECORD_NAME,
    CompositeResult,
    CompositeStage,
    run,
)
from real2sim.show.composites import draw_contact_sheet

__all__ = [
    "BLENDS",
    "CAPTURE_CUTOUTS",
    "COCO_NAME",
    "COMPOSITE",
    "DATA_YAML",
    "DEFAULT_OBJECT_SIZE",
    "DEFAULT_SUPPORTS",
    "KIND",
    "LOWER_PART",
    "MAX_UPSCALE",
    "MIN_OBJECT_PIXELS",
    "MIN_PLANE_INLIERS",
    "NOMINAL_FIELD_OF_VIEW",
    "OBJECT_CLASSES",
    "OBJECT_SIZES",
    "RECORD_NAME",
    "RESOLUTIONS",
    "SUPPORT_PREFERENCES",
    "SUPPORT_SURFACES",
    "UPSCALE_WARNING",
    "Blend",
    "CompositeConfig",
    "CompositeResult",
    "CompositeStage",
    "Cutout",
    "Layer",
    "Look",
    "Placement",
    "Plane",
    "Progress",
    "Resolution",
    "Scene",
    "Setting",
    "SupportSurface",
    "ViewCamera",
    "apply_layer",
    "asset_files",
    "box_iou",
    "config_params",
    "draw_contact_sheet",
    "estimate_look",
    "fit_view_plane",
    "grabcut",
    "load_scene",
    "make_layer",
    "object_classes",
    "run",
    "supports_for",
    "target_nodes",
    "yolo_label",
]
