"""The paper's published navigation results (Table ``tab:nav_results``), transcribed verbatim.

Values are percentages as printed, kept as the printed strings so their precision is known
(one cell, Random/TA/Fully-Routine RCS, is printed with two decimals: ``+0.29``).
"""

from __future__ import annotations

from decimal import Decimal

PAPER_SCENARIOS: tuple[str, ...] = ("random", "semi-routine", "routine", "average")

PAPER_SCANS: tuple[str, ...] = (
    "Z6MFQCViBuw",
    "QUCTc6BB5sX",
    "X7HyMhZNoso",
    "oLBMNvg9in8",
    "2azQ1b91cZZ",
    "TbHJrupSAjP",
    "8194nk5LbLH",
    "zsNo4HB9uLZ",
    "EU6Fwq7SyZv",
    "x8F5xyUWy9e",
)
"""The ten Matterport3D scans of the paper's table (supplement), cheapest to score first."""


def is_paper_scan(name: str) -> bool:
    """One of the paper's ten scans (its rows are only comparable on them)."""
    return name in PAPER_SCANS


"""Column groups of the table (Fully-Routine is real2sim's ``routine``)."""

PAPER_POLICIES: tuple[str, ...] = ("Random", "Oracle", "RL", "TAP-RL", "LLM", "TAP-LLM")

# policy, metric, then Static DOM RCS for Random, Semi-Routine, Fully-Routine and Average.
_TABLE = """
Random   SR  42.0 74.4 +43.5  42.0 54.7 +23.2  42.0 48.3 +13.0  42.0 59.1 +29.0
Random   TA  33.5 24.4 -37.3  33.5 36.6  +8.4  33.5 33.6 +0.29  33.5 31.2  -6.8
Oracle   SR  90.2 78.4 -13.0  90.2 75.1 -16.8  90.2 55.9 -38.0  90.2 69.8 -22.6
Oracle   TA  45.6 54.4 +16.2  45.6 50.6  +9.8  45.6 32.7 -28.3  45.6 45.9  +0.6
RL       SR  61.8 33.4 -45.9  61.8 21.8 -64.7  61.8 12.2 -80.1  61.8 22.4 -63.7
RL       TA  59.8 36.5 -38.9  59.8 29.8 -50.1  59.8 24.1 -59.6  59.8 30.1 -49.6
TAP-RL   SR  59.1 55.2  -6.6  59.1 57.8  -2.3  59.1 55.2  -6.7  59.1 56.0  -5.2
TAP-RL   TA  41.6 37.3 -10.3  41.6 35.8 -14.0  41.6 32.1 -22.9  41.6 35.1 -15.7
LLM      SR  28.5 43.3 +34.1  28.5 47.2 +39.6  28.5 34.2 +16.7  28.5 41.6 +31.4
LLM      TA  24.3 30.7 +20.9  24.3 31.3 +22.3  24.3 21.7 -10.8  24.3 27.9 +12.9
TAP-LLM  SR  50.6 49.4  -2.4  50.6 53.2  +4.8  50.6 47.9  -5.4  50.6 50.2  -0.9
TAP-LLM  TA  36.9 33.8  -8.5  36.9 34.6  -6.3  36.9 32.4 -12.2  36.9 33.6  -9.0
"""


def paper_table() -> dict[tuple[str, str, str], tuple[Decimal, Decimal, Decimal]]:
    """``(policy, metric, scenario) -> (Static, DOM, RCS)`` as printed, for all 48 cells."""
    table: dict[tuple[str, str, str], tuple[Decimal, Decimal, Decimal]] = {}
    for line in _TABLE.strip().splitlines():
        policy, metric, *values = line.split()
        for i, scenario in enumerate(PAPER_SCENARIOS):
            static, dom, rcs = values[3 * i : 3 * i + 3]
            table[(policy, metric, scenario)] = (Decimal(static), Decimal(dom), Decimal(rcs))
    return table


PAPER_POLICY_OF: dict[str, str] = {
    "random": "Random",
    "oracle": "Oracle",
    "ppo": "RL",
    "tap-ppo": "TAP-RL",
    "llm": "LLM",
    "tap-llm": "TAP-LLM",
}
"""Our agent -> the paper's row it reproduces (``tap`` is a heuristic the paper does not have;
``lgx-embed`` stands in for LLM offline but is not the paper's agent, so it has no row)."""

RCS_CELLS_NOT_REPRODUCED: dict[tuple[str, str, str], str] = {
    ("Random", "TA", "random"): (
        "printed -37.3; (24.4-33.5)/max(24.4, 33.5) = -27.2. The printed value is "
        "(24.4-33.5)/24.4: divided by DOM, not by the larger value."
    ),
    ("RL", "SR", "routine"): (
        "printed -80.1; (12.2-61.8)/61.8 = -80.26, and no Static, DOM within the printed "
        "rounding (+-0.05) gives -80.1 (the interval is -80.36..-80.16)."
    ),
}
"""The cells the RCS formula does not reproduce within the table's rounding, and why."""
