# The capture manifest of the example lab: rooms the folder names do not say, and the walkable
# links between locations with their distances in metres (measured with a tape).
nodes:
  sofa: {room: Lounge}
  meeting_table: {room: Office}
  corridor: {room: null}
edges:
  - {source: corridor, target: office_desk, distance: 3.0}
  - {source: corridor, target: office_printer, distance: 3.2}
  - {source: office_desk, target: meeting_table, distance: 4.1}
  - {source: office_printer, target: meeting_table, distance: 3.5}
  - {source: meeting_table, target: sofa, distance: 3.0}
  - {source: sofa, target: kitchenette, distance: 3.0}
  - {source: corridor, target: kitchenette, distance: 6.2}
  - {source: corridor, target: bathroom, distance: 4.0}
# Surfaces objects can rest on, which a detector does not find in these drawings (and "counter"
# and "shelf" are not even classes of the shipped one): marked by hand as boxes [x0, y0, x1, y1]
# in pixels of each photo. A desk's, a table's, a counter's box is its thin top.
supports:
  office_desk/view_1.jpg:
    - {class: desk, box: [30, 240, 251, 256]}
  office_desk/view_2.jpg:
    - {class: desk, box: [28, 240, 249, 256]}
  office_printer/view_1.jpg:
    - {class: shelf, box: [13, 100, 124, 371]}
  office_printer/view_2.jpg:
    - {class: shelf, box: [0, 100, 84, 371]}
  meeting_table/view_1.jpg:
    - {class: table, box: [64, 240, 285, 256]}
  meeting_table/view_2.jpg:
    - {class: table, box: [0, 240, 202, 256]}
  sofa/view_1.jpg:
    - {class: couch, box: [13, 250, 274, 361]}
  sofa/view_2.jpg:
    - {class: couch, box: [0, 250, 251, 361]}
  kitchenette/view_1.jpg:
    - {class: counter, box: [60, 240, 281, 256]}
  kitchenette/view_2.jpg:
    - {class: counter, box: [3, 240, 224, 256]}
  bathroom/view_1.jpg:
    - {class: sink, box: [69, 140, 170, 231]}
  bathroom/view_2.jpg:
    - {class: sink, box: [6, 140, 107, 231]}
