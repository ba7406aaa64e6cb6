"""One colour and line style per study variant, shared by every figure (run and study plots).

A reader compares figures by colour: the AFV is the same green in the path, the yaw rate,
the friction plane and its polygon; the single-factor baseline (true load, feed-forward
steering, AFV, no actuator dynamics: one run that appears in groups A to D) is always the
same grey. Keys are the study's variant names; ``baseline`` is the shared baseline run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Style:
    """Line colour and style of one variant (matplotlib names)."""

    color: str
    linestyle: str = "-"

    def kw(self) -> dict[str, Any]:
        """As keyword arguments of ``Axes.plot``."""
        return {"color": self.color, "linestyle": self.linestyle}


#: variant -> style; every (colour, line style) pair is used once.
STYLES: dict[str, Style] = {
    "baseline": Style("tab:gray", "-"),
    # A: vertical load estimation
    "st": Style("tab:red", "-"),
    "ltxy": Style("tab:orange", "-"),
    "ltrpz": Style("tab:blue", "-"),
    # B: objective and eq. (24), lag-only plant
    "jz": Style("tab:red", "--"),
    "jz + eq. 24": Style("tab:orange", "--"),
    "jd": Style("tab:purple", "--"),
    "jd + eq. 24": Style("tab:blue", "--"),
    # C: constraint sets, rate-only plant
    "box": Style("tab:brown", "-"),
    "circle": Style("tab:pink", "-"),
    "octagon": Style("tab:olive", "-"),
    "afv": Style("tab:green", "-"),
    # D: steering precision
    "normal": Style("tab:cyan", "-"),
    # E: combined scenarios, hardware plant
    "scenario 1": Style("tab:green", "-."),
    "scenario 2": Style("tab:cyan", "-."),
    "scenario 3": Style("tab:orange", "-."),
    "scenario 4": Style("tab:olive", "-."),
}
#: The colour of the AFV polygon wherever one is drawn (the AFV's own colour).
AFV_POLYGON_COLOR = STYLES["afv"].color
#: Reference path / yaw rate and the friction limit.
REFERENCE = Style("black", ":")
#: Cycle for labels outside the table (single runs, ad-hoc overlays).
_CYCLE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def style_of(variant: str) -> Style:
    """The style of a study variant (KeyError for a name outside the table)."""
    return STYLES[variant]


def style_for(label: str, index: int, styles: dict[str, Style] | None = None) -> Style:
    """The style of an overlaid trace: from ``styles`` (label -> style) when given and
    listed, else the ``index``-th colour of a fixed cycle, solid."""
    if styles is not None and label in styles:
        return styles[label]
    return Style(_CYCLE[index % len(_CYCLE)], "-")
