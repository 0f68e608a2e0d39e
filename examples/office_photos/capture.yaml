# The capture manifest of the example office: three places around one desk, photographed
# walking around it (one frame per second). The folder names say no room on purpose: tagging
# infers it from what YOLO sees. The walkable links are known; their lengths are not measured,
# so give --poses to `real2sim build` to place the nodes and measure the edges (in COLMAP's
# units: add `scale:` with one measured distance for metres).
edges:
  - {source: desk_front, target: desk_corner}
  - {source: desk_corner, target: desk_side}
