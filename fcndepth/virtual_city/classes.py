"""Per-pixel class ids of the virtual city (the ``class_id`` of a batch and the ``class/*.png`` files).

The ids are small integers stored as an 8-bit grey PNG. They follow what an obstacle detector needs to
tell apart: drivable and walkable ground, fixed structures, thin vertical obstacles, vegetation, vehicles,
horizontal structures a drone can fly under or into, sky (no surface within the render distance), and people
(id 10, after the sky: added later, so that the older ids and class PNGs keep their meaning).

| id | name | what |
|---|---|---|
| 0 | ground | grass, soil, plazas: ground that is neither road nor sidewalk |
| 1 | road | asphalt, lane markings, kerb stones |
| 2 | sidewalk | paved walkways beside roads |
| 3 | building | façades and roofs |
| 4 | pole | street-light and traffic-light poles, sign posts, overpass pillars |
| 5 | tree | trunks, crowns, low branches |
| 6 | car | parked cars |
| 7 | overhead | structures above the road: overpass decks, sign gantries and panels, light arms, signal heads |
| 8 | wall | walls and fences |
| 9 | sky | no surface hit within the render distance |
| 10 | person | pedestrians on the sidewalks (``world.pedestrian_density``) |
"""

from __future__ import annotations

from fcndepth.errors import ConfigError

GROUND = 0
ROAD = 1
SIDEWALK = 2
BUILDING = 3
POLE = 4
TREE = 5
CAR = 6
OVERHEAD = 7
WALL = 8
SKY = 9
PERSON = 10

CLASS_NAMES: tuple[str, ...] = (
    "ground", "road", "sidewalk", "building", "pole", "tree", "car", "overhead", "wall", "sky", "person",
)
NUM_CLASSES = len(CLASS_NAMES)

# RGB colours (0-255) for visualising class maps (contact sheet); chosen to be distinct, not realistic.
CLASS_COLORS: tuple[tuple[int, int, int], ...] = (
    (110, 160, 60),   # ground
    (128, 64, 128),   # road
    (244, 35, 232),   # sidewalk
    (70, 70, 70),     # building
    (153, 153, 153),  # pole
    (107, 142, 35),   # tree
    (0, 0, 142),      # car
    (250, 170, 30),   # overhead
    (190, 153, 153),  # wall
    (70, 130, 180),   # sky
    (220, 20, 60),    # person
)

# Classes that are obstacles for a moving robot (everything above the ground that is not sky).
OBSTACLE_CLASSES: frozenset[int] = frozenset({BUILDING, POLE, TREE, CAR, OVERHEAD, WALL, PERSON})


def class_name(class_id: int) -> str:
    """Return the name of ``class_id``.

    Raises:
        ConfigError: if the id is not one of :data:`CLASS_NAMES`.
    """
    if not 0 <= int(class_id) < NUM_CLASSES:
        raise ConfigError(f"class id {class_id} unknown; ids are 0..{NUM_CLASSES - 1} ({', '.join(CLASS_NAMES)})")
    return CLASS_NAMES[int(class_id)]
