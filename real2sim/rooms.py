"""The room vocabulary and the tables that map things onto it.

Everything here is data from the paper (supplement, Table "Rooms and Portable Objects Mapping")
or an explicit, documented convention of real2sim; nothing is inferred at run time.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

# What seeing an object says about a room (used by real2sim.tag): its own module, re-exported
# here where it has always been importable from.
from real2sim.room_evidence import COCO_ROOM_EVIDENCE, room_scores

__all__ = [
    "COCO_ROOM_EVIDENCE",
    "DEFAULT_OBJECTS",
    "DEFAULT_OBJECT_ROOMS",
    "MP3D_REGION_ROOMS",
    "ROOMS",
    "ROOM_PORTABLE_OBJECTS",
    "ROOM_WORDS",
    "canonical_room",
    "object_id",
    "room_from_name",
    "room_scores",
]

# The ten household rooms of the paper's supplement table, in its order.
ROOMS: tuple[str, ...] = (
    "Bedroom",
    "Garage",
    "Dining",
    "Office",
    "Bathroom",
    "Kitchen",
    "Lounge",
    "Gym",
    "Outdoor",
    "Recreation",
)

# Supplement, Table "Rooms and Portable Objects Mapping for Experiments", verbatim.
ROOM_PORTABLE_OBJECTS: dict[str, tuple[str, ...]] = {
    "Bedroom": (
        "Charger",
        "Water Bottle",
        "Smartwatch",
        "Laptop",
        "Notebook",
        "Toothbrush",
        "Mug",
        "Flash Drive",
        "Phone",
        "Headphones",
        "Hat",
    ),
    "Garage": ("Screwdriver", "Flashlight", "Mug", "Phone", "Headphones", "Hat"),
    "Dining": (
        "Salt and Pepper Shakers",
        "Portable Speaker",
        "Charger",
        "Water Bottle",
        "Mug",
        "Bowl",
        "Phone",
        "Headphones",
        "Hat",
    ),
    "Office": (
        "Charger",
        "Laptop",
        "Hat",
        "Notebook",
        "Flash Drive",
        "Mug",
        "Phone",
        "Headphones",
    ),
    "Bathroom": ("Toothbrush", "Phone", "First-Aid Kit"),
    "Kitchen": (
        "Salt and Pepper Shakers",
        "Hat",
        "Mug",
        "Bowl",
        "Phone",
        "Headphones",
        "First-Aid Kit",
    ),
    "Lounge": (
        "Playing Cards",
        "Mug",
        "Portable Speaker",
        "Charger",
        "Water Bottle",
        "Laptop",
        "Phone",
        "Flash Drive",
        "Dice",
        "Headphones",
        "Hat",
    ),
    "Gym": ("Dumbbells", "Jumprope", "Smartwatch", "Phone", "Headphones", "Hat"),
    "Outdoor": (
        "Jumprope",
        "Smartwatch",
        "Portable Speaker",
        "Phone",
        "Water Bottle",
        "Headphones",
        "Hat",
    ),
    "Recreation": ("Playing Cards", "Dice", "Water Bottle", "Headphones", "Hat"),
}


def object_id(name: str) -> str:
    """The identifier real2sim uses for an object: lower case, words joined by '-'.

    "Salt and Pepper Shakers" -> "salt-and-pepper-shakers", "First-Aid Kit" -> "first-aid-kit",
    "water_bottle" -> "water-bottle". Users may type any of these spellings.
    """
    return re.sub(r"[^0-9a-z]+", "-", name.strip().lower()).strip("-")


def _invert(table: Mapping[str, Iterable[str]]) -> dict[str, tuple[str, ...]]:
    rooms_by_object: dict[str, list[str]] = {}
    for room, objects in table.items():
        for name in objects:
            rooms_by_object.setdefault(object_id(name), []).append(room)
    return {obj: tuple(rooms) for obj, rooms in rooms_by_object.items()}


# object id -> the rooms it lives in, in the table's room order; 21 objects as the paper says.
DEFAULT_OBJECT_ROOMS: dict[str, tuple[str, ...]] = _invert(ROOM_PORTABLE_OBJECTS)

# The object order of the paper's table (first appearance), used for the default object set.
DEFAULT_OBJECTS: tuple[str, ...] = tuple(DEFAULT_OBJECT_ROOMS)

# Matterport3D region codes (panorama_to_region.txt, last column) -> the paper's rooms.
# Hallways, stairs, closets, entryways, laundry and utility rooms, "other", junk and unlabelled
# regions map to None: such nodes are walked through but are never an object's destination.
MP3D_REGION_ROOMS: dict[str, str | None] = {
    "a": "Bathroom",  # bathroom
    "t": "Bathroom",  # toilet
    "b": "Bedroom",  # bedroom
    "k": "Kitchen",  # kitchen
    "l": "Lounge",  # living room
    "n": "Lounge",  # lounge
    "f": "Lounge",  # family room
    "v": "Lounge",  # tv room
    "d": "Dining",  # dining room
    "D": "Dining",  # dining booth
    "o": "Office",  # office
    "i": "Office",  # library
    "m": "Office",  # meeting room
    "w": "Gym",  # workout / gym / exercise
    "g": "Garage",  # garage
    "x": "Outdoor",  # outdoor
    "p": "Outdoor",  # porch / terrace / deck
    "y": "Outdoor",  # balcony
    "r": "Recreation",  # rec / game room
    "B": "Recreation",  # bar
    "c": None,  # closet
    "e": None,  # entryway / foyer / lobby
    "h": None,  # hallway
    "j": None,  # laundry room
    "s": None,  # stairs
    "u": None,  # utility room / tool room
    "z": None,  # other room
    "C": None,  # classroom
    "S": None,  # spa / sauna
    "Z": None,  # junk
    "-": None,  # no label
}

# Words in a folder or node name that name a room ("kitchen_2" -> Kitchen). Matched as whole
# words after splitting on anything that is not a letter.
ROOM_WORDS: dict[str, str] = {
    "bedroom": "Bedroom",
    "garage": "Garage",
    "dining": "Dining",
    "diningroom": "Dining",
    "office": "Office",
    "study": "Office",
    "lab": "Office",
    "bathroom": "Bathroom",
    "toilet": "Bathroom",
    "washroom": "Bathroom",
    "wc": "Bathroom",
    "kitchen": "Kitchen",
    "kitchenette": "Kitchen",
    "lounge": "Lounge",
    "living": "Lounge",
    "livingroom": "Lounge",
    "gym": "Gym",
    "outdoor": "Outdoor",
    "outdoors": "Outdoor",
    "garden": "Outdoor",
    "balcony": "Outdoor",
    "porch": "Outdoor",
    "terrace": "Outdoor",
    "recreation": "Recreation",
    "games": "Recreation",
    "playroom": "Recreation",
}


def canonical_room(name: str | None) -> str | None:
    """The canonical spelling of a room name given in any case ("kitchen" -> "Kitchen").

    Returns None for None or an empty string; raises KeyError for a name that is not a room.
    """
    if name is None or not str(name).strip():
        return None
    wanted = str(name).strip().lower()
    for room in ROOMS:
        if room.lower() == wanted:
            return room
    raise KeyError(name)


def room_from_name(name: str) -> str | None:
    """The room a location's name names, if any: "kitchen_2" -> "Kitchen", "hall" -> None."""
    for word in re.split(r"[^a-z]+", name.lower()):
        if word in ROOM_WORDS:
            return ROOM_WORDS[word]
    return None
