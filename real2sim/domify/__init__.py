"""DOMification: any scene graph -> a Dynamic Object Map, as the paper's supplement defines it.

The algorithm ("Implementing Object Placement"), for each portable object and episode:

1. choose a destination: any node (random scenario) or a node whose room is one of the
   object's rooms (static, semi-routine, routine; a habits file may also name nodes);
2. if it differs from the current node, walk the shortest path (by edge ``distance``) to it,
   one node per timestep;
3. stay at the destination for 2 or 3 timesteps (the arrival timestep counts as the first),
   drawn from the object's random stream;
4. repeat until T timesteps are filled. Static objects take one destination and never move.

Seeds: episode e (1-based) has seed S+e in the random, semi-routine and static scenarios and
S+1 in every episode of the routine scenario, so routine paths are identical across episodes
(with S=0 this is the paper's s=e and s=1). Object o's stream is ``random.Random(f"{seed}:{o}")``,
so an object's path depends only on its seed, its name, its places and the graph: adding an
object does not change the others, and per-object scenarios mix freely.

- :mod:`~real2sim.domify.config`: scenarios, ``PortableObject`` and ``DomifyConfig``
- :mod:`~real2sim.domify.habits`: reading a habits file
- :mod:`~real2sim.domify.objects`: the objects to place and their destinations
- :mod:`~real2sim.domify.paths`: an object's walk and the shortest paths, on demand
- :mod:`~real2sim.domify.limits`: T, E and DOM-size limits, checked before any work
- :mod:`~real2sim.domify.generate`: ``run`` (graph -> DOM document) and ``timeline``
- :mod:`~real2sim.domify.files`: domify from a file to a file
- :mod:`~real2sim.domify.stage`: the pipeline stage ``DOMIFY``
"""

from __future__ import annotations

from real2sim.domify.config import (
    SCENARIOS,
    DomifyConfig,
    PortableObject,
    Scenario,
    episode_seed,
    normalise_scenario,
    parse_scenario_spec,
)
from real2sim.domify.files import (
    default_output,
    file_argument,
    revision_name_shadows_a_file,
    run_file,
)
from real2sim.domify.generate import DomResult, run, timeline
from real2sim.domify.habits import read_habits
from real2sim.domify.limits import (
    MAX_DOM_BYTES,
    MAX_EPISODES,
    MAX_OBJECT_STEPS,
    MAX_STEPS,
    check_counts,
    check_dom_size,
)
from real2sim.domify.objects import destinations, placeable_objects, resolve_objects
from real2sim.domify.paths import SEARCH_BUDGET, STAY_CHOICES, ShortestPaths, object_path
from real2sim.domify.stage import DOMIFY, DomifyStage

__all__ = [
    "DOMIFY",
    "MAX_DOM_BYTES",
    "MAX_EPISODES",
    "MAX_OBJECT_STEPS",
    "MAX_STEPS",
    "SCENARIOS",
    "SEARCH_BUDGET",
    "STAY_CHOICES",
    "DomResult",
    "DomifyConfig",
    "DomifyStage",
    "PortableObject",
    "Scenario",
    "ShortestPaths",
    "check_counts",
    "check_dom_size",
    "default_output",
    "destinations",
    "episode_seed",
    "file_argument",
    "normalise_scenario",
    "object_path",
    "parse_scenario_spec",
    "placeable_objects",
    "read_habits",
    "resolve_objects",
    "revision_name_shadows_a_file",
    "run",
    "run_file",
    "timeline",
]
