"""What seeing an object says about the room it is in: the evidence tables of room inference.

A table row is ``class -> {room: weight}``. A weight is the share of a sighting's evidence that
goes to a room; a class's weights add up to at most 1. A weight of 1 on one room means the
object is (almost) only found there (toilet, oven, bed); weights spread over rooms mean it is
common in all of them (a sink: Bathroom and Kitchen alike); what is left below 1 is evidence
for no room in particular. Every row's reason is in docs/rooms.md (its tables are tested to be
these tables). People, pets, things carried everywhere (backpack, handbag, cell phone) and
the fabric of a building (walls, windows, doors, lights, pictures, shelves) give no evidence.
"""

from __future__ import annotations

import functools
import re
import textwrap
from collections.abc import Mapping


def _weights(text: str) -> dict[str, dict[str, float]]:
    """A table written one row a line, "class: Room weight, Room weight" ('#' starts a comment),
    as ``{class: {room: weight}}``: the form docs/rooms.md shows, easy to read and compare."""
    table: dict[str, dict[str, float]] = {}
    for line in text.splitlines():
        row = line.split("#", 1)[0].strip()
        if row:
            name, _, weights = row.partition(":")
            pairs = (part.split() for part in weights.split(","))
            table[name.strip()] = {room: float(weight) for room, weight in pairs}
    return table


def _names(text: str) -> dict[str, str]:
    """``{name: class}`` from lines "class: name, name, ..."; an indented line goes on with the
    names of the line above."""
    names: dict[str, str] = {}
    evidence = ""
    for line in textwrap.dedent(text).splitlines():
        if not line.strip():
            continue
        listed = line
        if not line[0].isspace() or not evidence:
            evidence, _, listed = line.strip().partition(":")
        names.update(dict.fromkeys((n.strip() for n in listed.split(",") if n.strip()), evidence))
    return names


# The 80 classes of COCO (the YOLO models' vocabulary) that say something about a room.
COCO_ROOM_EVIDENCE: dict[str, dict[str, float]] = _weights(
    """
    # Bathroom
    toilet: Bathroom 1  # only bathrooms and toilets have one
    toothbrush: Bathroom 0.9  # kept by the washbasin; the rest for a bag or a bedside
    hair drier: Bathroom 0.6, Bedroom 0.4  # used at the bathroom mirror or the bedroom dresser
    sink: Bathroom 0.5, Kitchen 0.5  # in every bathroom and kitchen: alone, a tie
    # Bedroom
    bed: Bedroom 1  # only bedrooms have beds
    teddy bear: Bedroom 0.6, Recreation 0.2  # a child's bedroom, sometimes a playroom
    suitcase: Bedroom 0.5, Garage 0.2  # kept in the bedroom, stored in the garage
    tie: Bedroom 0.5  # kept in the bedroom wardrobe
    # Kitchen
    oven: Kitchen 1  # only kitchens have one
    microwave: Kitchen 1  # only kitchens have one
    refrigerator: Kitchen 1  # only kitchens have one
    toaster: Kitchen 1  # only kitchens have one
    knife: Kitchen 0.6, Dining 0.4  # cut with in the kitchen, eaten with at the table
    fork: Dining 0.5, Kitchen 0.5  # as much the table's as the kitchen's
    spoon: Dining 0.5, Kitchen 0.5  # as much the table's as the kitchen's
    bowl: Kitchen 0.5, Dining 0.5  # the paper's table puts its Bowl in Dining and Kitchen
    cup: Kitchen 0.1, Dining 0.1, Office 0.1, Lounge 0.1  # the paper's Mug: a portable object
    bottle: Kitchen 0.1, Dining 0.1, Office 0.1, Lounge 0.1  # the paper's Water Bottle: portable
    banana: Kitchen 0.6, Dining 0.4  # fruit is kept in the kitchen, eaten at the table
    apple: Kitchen 0.6, Dining 0.4  # fruit is kept in the kitchen, eaten at the table
    orange: Kitchen 0.6, Dining 0.4  # fruit is kept in the kitchen, eaten at the table
    broccoli: Kitchen 0.6, Dining 0.4  # cooked in the kitchen, served at the table
    carrot: Kitchen 0.6, Dining 0.4  # cooked in the kitchen, served at the table
    # Dining
    dining table: Dining 0.5, Kitchen 0.2, Office 0.2, Lounge 0.1  # COCO's name for any table
    wine glass: Dining 0.6, Kitchen 0.2, Lounge 0.2  # the dining table, the kitchen, the sofa
    sandwich: Dining 0.5, Kitchen 0.5  # food: made in the kitchen, eaten at the table
    hot dog: Dining 0.5, Kitchen 0.5  # food: made in the kitchen, eaten at the table
    pizza: Dining 0.5, Kitchen 0.5  # food: made in the kitchen, eaten at the table
    donut: Dining 0.5, Kitchen 0.5  # food: made in the kitchen, eaten at the table
    cake: Dining 0.5, Kitchen 0.5  # food: made in the kitchen, eaten at the table
    chair: Office 0.4, Dining 0.3, Lounge 0.2  # alone, a desk's; diners show a table
    # Lounge
    couch: Lounge 1  # the living room's piece of furniture
    tv: Lounge 0.6, Office 0.3, Bedroom 0.1  # living rooms; YOLO calls monitors tv too
    remote: Lounge 0.8, Bedroom 0.2  # next to the living room's TV, sometimes the bedroom's
    potted plant: Lounge 0.5, Office 0.3, Outdoor 0.2  # living rooms, then offices and terraces
    vase: Lounge 0.5, Dining 0.3  # living and dining rooms
    clock: Kitchen 0.3, Lounge 0.3, Office 0.2, Bedroom 0.2  # any room of the house
    # Office
    keyboard: Office 1  # a computer keyboard: a desk
    mouse: Office 1  # a computer mouse: a desk
    laptop: Office 0.5, Lounge 0.25, Bedroom 0.25  # the paper's Laptop: Bedroom, Office, Lounge
    book: Office 0.5, Lounge 0.3, Bedroom 0.2  # studies first, then living rooms, bedrooms
    scissors: Office 0.6, Kitchen 0.4  # the desk drawer, then the kitchen
    # Garage
    car: Garage 0.6, Outdoor 0.4  # indoors only a garage holds one; outdoors cars are everywhere
    motorcycle: Garage 0.6, Outdoor 0.4  # as a car: indoors only in a garage
    bicycle: Garage 0.6, Outdoor 0.4  # stored in the garage, ridden outside
    truck: Outdoor 0.6, Garage 0.4  # too big for most garages: mostly the street
    skis: Garage 0.6, Outdoor 0.4  # stored in the garage, used outdoors
    snowboard: Garage 0.6, Outdoor 0.4  # as skis: stored in the garage
    surfboard: Garage 0.5, Outdoor 0.5  # stored in the garage, used outdoors
    skateboard: Outdoor 0.5, Garage 0.5  # stored in the garage, ridden outdoors
    # Outdoor
    bench: Outdoor 0.7, Gym 0.3  # parks and streets; the rest for a gym's weight bench
    traffic light: Outdoor 1  # only streets have them
    fire hydrant: Outdoor 1  # only streets have them
    stop sign: Outdoor 1  # only streets have them
    parking meter: Outdoor 1  # only streets have them
    bus: Outdoor 1  # only outdoors
    train: Outdoor 1  # only outdoors
    airplane: Outdoor 1  # only outdoors
    boat: Outdoor 1  # only outdoors
    bird: Outdoor 0.7  # mostly wild birds outside; the rest for a pet or a picture
    horse: Outdoor 1  # only outdoors
    sheep: Outdoor 1  # only outdoors
    cow: Outdoor 1  # only outdoors
    elephant: Outdoor 1  # only outdoors
    bear: Outdoor 1  # only outdoors
    zebra: Outdoor 1  # only outdoors
    giraffe: Outdoor 1  # only outdoors
    kite: Outdoor 1  # only flown outdoors
    umbrella: Outdoor 0.6  # carried outside, a parasol on a terrace; the rest for a hall stand
    frisbee: Outdoor 0.6, Recreation 0.4  # thrown outdoors, kept in a games room
    # Gym and Recreation (sports gear)
    sports ball: Recreation 0.4, Gym 0.3, Outdoor 0.3  # indoors a games room's (billiards), a gym's
    tennis racket: Gym 0.5, Outdoor 0.3, Recreation 0.2  # a gym's first, the court, table tennis
    baseball bat: Gym 0.4, Outdoor 0.4, Garage 0.2  # a gym or a field; stored in the garage
    baseball glove: Gym 0.4, Outdoor 0.4, Recreation 0.2  # a gym or a field; kept in a games room
    """
)

# Objects COCO has no class for, as open-vocabulary detectors and annotated object lists (the
# Matterport/REVERIE ones) name them.
OTHER_ROOM_EVIDENCE: dict[str, dict[str, float]] = _weights(
    """
    # Bathroom
    bathtub: Bathroom 1  # only bathrooms have one
    shower: Bathroom 1  # only bathrooms have one
    washbasin: Bathroom 0.9, Kitchen 0.1  # a basin is the bathroom's sink
    bathroom cabinet: Bathroom 1  # bath, medicine and vanity cabinets hang in bathrooms
    towel: Bathroom 0.7, Kitchen 0.15, Gym 0.15  # bathrooms; tea towels, gym towels
    toiletry: Bathroom 0.8, Bedroom 0.2  # soap, shampoo: the bathroom, a dresser
    mirror: Bathroom 0.4, Bedroom 0.3  # every bathroom, most bedrooms; halls
    # Bedroom
    nightstand: Bedroom 1  # only bedrooms have one
    pillow: Bedroom 0.6, Lounge 0.3  # on beds first, on sofas next
    cushion: Lounge 0.7, Bedroom 0.2  # on sofas first, on beds next
    dresser: Bedroom 0.9  # a bedroom's chest of drawers or dressing table
    wardrobe: Bedroom 0.8  # clothes are kept in the bedroom
    clothes: Bedroom 0.6, Bathroom 0.1  # the bedroom first; a robe in the bathroom
    lamp: Bedroom 0.4, Lounge 0.35, Office 0.15  # bedside first, then living rooms, desks
    # Kitchen
    kitchen cabinet: Kitchen 1  # named for the kitchen (counter, island, hood, backsplash too)
    countertop: Kitchen 0.7, Bathroom 0.3  # kitchen counters first, bathroom vanity tops next
    dishwasher: Kitchen 1  # only kitchens have one
    plate: Dining 0.6, Kitchen 0.4  # set on the table, kept in the kitchen
    condiments: Kitchen 0.6, Dining 0.4  # kept in the kitchen, put on the table
    stool: Kitchen 0.5, Recreation 0.3  # bar stools: kitchen islands, bars
    trash can: Kitchen 0.3, Bathroom 0.2, Office 0.2  # every kitchen, bathrooms, offices
    # Dining
    dining chair: Dining 0.9, Kitchen 0.1  # named for the dining room
    chandelier: Dining 0.5, Lounge 0.3  # hangs over dining tables, in living rooms too
    tablecloth: Dining 0.8, Kitchen 0.2  # covers dining tables, kitchen tables
    highchair: Dining 0.6, Kitchen 0.4  # at the family table, in the kitchen
    wine cabinet: Dining 0.4, Recreation 0.3, Kitchen 0.3  # dining rooms, bars, kitchens
    candle: Dining 0.4, Lounge 0.3, Bedroom 0.1  # dining tables first, living rooms next
    # Lounge
    armchair: Lounge 0.8, Bedroom 0.1, Office 0.1  # the living room's seat; bedrooms, studies
    coffee table: Lounge 0.9  # stands before the sofa
    side table: Lounge 0.6, Bedroom 0.3  # by the sofa, or by the bed
    fireplace: Lounge 0.8, Dining 0.1, Bedroom 0.1  # the living room's hearth, some others
    ottoman: Lounge 0.8, Bedroom 0.2  # a footrest by the sofa or the bed
    tv stand: Lounge 0.7, Bedroom 0.3  # under the living room's TV, sometimes the bedroom's
    rug: Lounge 0.4, Bedroom 0.3  # living rooms and bedrooms
    piano: Lounge 0.6, Recreation 0.4  # living rooms, music or games rooms
    speaker: Lounge 0.5, Recreation 0.3  # the living room's music, the games room's
    bookshelf: Office 0.5, Lounge 0.4, Bedroom 0.1  # studies and offices first, then living rooms
    # Office
    desk: Office 0.7, Bedroom 0.3  # offices and studies; bedrooms have desks too
    office chair: Office 1  # named for the office
    file cabinet: Office 1  # only offices keep files in one
    whiteboard: Office 0.9  # offices and meeting rooms (blackboards, bulletin boards too)
    # Gym and Recreation
    exercise machine: Gym 1  # treadmills, bikes, weights: a gym
    pool table: Recreation 1  # the games room's table
    dice: Recreation 0.6, Lounge 0.4  # the paper's Dice: Recreation and Lounge
    # Garage
    tool: Garage 0.8  # tools, axes, workbenches live in the garage
    ladder: Garage 0.6  # stored in the garage; the rest for a utility room
    # Outdoor
    patio: Outdoor 1  # balconies, decks, porches: outdoors
    fence: Outdoor 0.9  # fences stand outside
    grill: Outdoor 0.8, Kitchen 0.2  # barbecues are outdoors; some kitchens have a grill
    """
)

# Every class that gives evidence; COCO's names and the others never clash.
ROOM_EVIDENCE: dict[str, dict[str, float]] = {**COCO_ROOM_EVIDENCE, **OTHER_ROOM_EVIDENCE}

# Other names of the evidence classes: every Matterport3D/REVERIE object name (after '#' -> ' ')
# that says something about a room, and common spellings of the same things, after the class
# they count as. A name in none of the tables gives no evidence (docs/rooms.md says why).
EVIDENCE_NAMES: dict[str, str] = _names(
    """
    toilet: toilet bowl, toilet cistern, toilet paper, toilet brush, toilet plunger,
        toilet seat liner dispenser, commode
    sink: sink / basin, faucet, tap, drawer sink table
    washbasin: basin, water basin, vessel sink, toilet sink, washbasin top, washbasin counter
    bathroom cabinet: bath cabinet, medicine cabinet, vanity
    shower: shower wall, showerhead, shower head, shower door, shower pipe, shower bar,
        shower valve, shower curtain rod
    towel: towel bar, towel shelf, paper towel dispenser
    toiletry: soap, soap dispenser, liquid soap, shampoo, handwash, cosmetics
    mirror: wall mirror, mirror frame
    bed: bedpost, headboard, bed sheet, bed curtain, blanket
    nightstand: bedside table
    dresser: dressing table
    wardrobe: closet
    clothes: clothing, clothing stand, dress, robe, coat, hanger, coat hanger
    lamp: table lamp, table light, oil lamp
    oven: stove, range
    toaster: toaster oven
    refrigerator: fridge, freezer
    kitchen cabinet: kitchen counter, kitchen island, kitchen hood, range hood, extractor,
        back splash
    countertop: counter
    bowl: fruit bowl
    trash can: trashcan, bin, recycle bin, trash
    bottle: bottles
    dining table: table, round table, table /w books, table w/ clutter, table with clutter
    chair: chairs, background chair, cluttered chair, chair /w books, chair /w clutter
    wine cabinet: whineshelf
    candle: candles, candlestick
    couch: sofa, l shape sofa, sofa set
    armchair: sofa chair, lounge chair
    coffee table: teapoy
    side table: sidetable, end table, small table / stand, stand / small table
    fireplace: old fireplace, fireplace wall, fireplace counter, fireplace heart, fire dish,
        firewood
    ottoman: footrest, footstool
    pillow: bed pillow
    cushion: throw pillow
    tv: television, tv set
    tv stand: television table
    rug: carpet
    potted plant: plant, flowerpot, plant vase, table plant, plant soil
    vase: flower vase, table vase, table vase soil, flowers
    clock: wall clock
    book: books, box /w books, boxes /w books
    bookshelf: book display, bookcase
    desk: wall desk, reading table
    whiteboard: blackboard, bulletin board
    exercise machine: treadmill, exercise bike, rowing machine, weight machine, weights, dumbbell,
        gym equip, fitness device
    pool table: pool sticks
    dice: playing cards
    sports ball: ball
    tool: axe, toolbox, workbench
    patio: balcony, deck, porch, terrace
    """
)


@functools.lru_cache(maxsize=4096)  # a node's few names are looked up several times each
def evidence_class(name: str) -> str | None:
    """The evidence class a detected or annotated object name counts as, or None.

    Case, '#' (REVERIE's word separator) and repeated spaces do not matter: "Coffee#Table" and
    "coffee table" are the same name. A class of :data:`ROOM_EVIDENCE` counts as itself, a name
    of :data:`EVIDENCE_NAMES` as its class ("sofa" -> "couch"); any other name as nothing.
    """
    key = re.sub(r"\s+", " ", str(name).replace("#", " ")).strip().lower()
    if key in ROOM_EVIDENCE:
        return key
    return EVIDENCE_NAMES.get(key)


def room_scores(support: Mapping[str, float]) -> dict[str, float]:
    """Evidence for each room from how much of each class was seen (class -> support, e.g. the
    number of views weighted by confidence): the sum of ``weight * support`` over the classes,
    each counted as its :func:`evidence_class`. Rooms without evidence are left out."""
    scores: dict[str, float] = {}
    for name, amount in support.items():
        evidence = evidence_class(name)
        for room, weight in ROOM_EVIDENCE.get(evidence or "", {}).items():
            scores[room] = scores.get(room, 0.0) + weight * float(amount)
    return scores
