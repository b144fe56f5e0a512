"""The plants a scenario may name (``[plant] kind = ...``), one module each.

``make_plant`` builds one from a scenario's ``[plant]`` table; ``layout`` and ``axes``
look a plant layout up by its id (a learned model stores the id of the layout it was
trained on). docs/platforms.md says how to add a plant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from wmbench.config import AxisSet
from wmbench.errors import WmbenchError
from wmbench.sim.plants import bicycle, quadrotor2d, unicycle
from wmbench.sim.plants.base import Layout, Plant, Quantity
from wmbench.vocabulary import PLANTS

__all__ = ["DEFAULT", "UNICYCLE", "Layout", "Plant", "Quantity", "axes", "layout",
           "make_plant"]

DEFAULT = PLANTS[0]
UNICYCLE = unicycle.Unicycle()
_MAKERS: dict[str, Callable[..., Plant]] = {
    "unicycle": lambda params, limits, where, pair, dt: unicycle.make(params, limits, where,
                                                                      pair),
    "bicycle": bicycle.make,
    "quadrotor2d": quadrotor2d.make,
}
_LAYOUTS: dict[str, tuple[Layout, AxisSet]] = {
    unicycle.LAYOUT.id: (unicycle.LAYOUT, UNICYCLE.axes),
    bicycle.LAYOUT.id: (bicycle.LAYOUT, bicycle.AXES),
    bicycle.LAYOUT_GYRO.id: (bicycle.LAYOUT_GYRO, bicycle.AXES_GYRO),
    quadrotor2d.LAYOUT.id: (quadrotor2d.LAYOUT, quadrotor2d.AXES),
}
assert tuple(_MAKERS) == PLANTS


def make_plant(table: dict[str, Any], limits: dict[str, Any], where: str, pair,
               dt: float) -> Plant:
    """The plant of a scenario: ``table`` its ``[plant]`` table (``kind`` and the plant's
    parameters), ``limits`` its ``[limits]`` table, ``pair`` the scenario's [lo, hi]
    reader, ``dt`` its time step. Bad input is one WmbenchError naming the field."""
    params = dict(table)
    kind = params.pop("kind", DEFAULT)
    if kind not in _MAKERS:
        raise WmbenchError(f"{where}: unknown plant {kind!r}; known: {', '.join(PLANTS)}")
    return _MAKERS[kind](params, limits, where, pair, dt)


def layout(layout_id: str) -> Layout:
    """The layout of a plant by its id (``unicycle``)."""
    try:
        return _LAYOUTS[layout_id][0]
    except KeyError:
        raise WmbenchError(f"unknown plant layout {layout_id!r}; known: "
                           f"{', '.join(_LAYOUTS)}") from None


def axes(layout_id: str) -> AxisSet:
    """The condition axes of a plant layout by its id."""
    layout(layout_id)
    return _LAYOUTS[layout_id][1]
