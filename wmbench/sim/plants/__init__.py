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
from wmbench.sim.plants.base import Layout, Plant, Quantity, Variant
from wmbench.vocabulary import PLANTS

__all__ = ["DEFAULT", "UNICYCLE", "Layout", "Plant", "Quantity", "Variant", "axes",
           "layout", "make_plant"]

DEFAULT = PLANTS[0]
UNICYCLE = unicycle.Unicycle()
_MAKERS: dict[str, Callable[..., Plant]] = {
    "unicycle": lambda params, limits, where, pair, dt: unicycle.make(params, limits, where,
                                                                      pair),
    "bicycle": bicycle.make,
    "quadrotor2d": quadrotor2d.make,
}
_VARIANTS: dict[str, Variant] = {v.layout.id: v for v in (
    unicycle.VARIANT, bicycle.VARIANT, bicycle.VARIANT_GYRO, quadrotor2d.VARIANT)}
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
    return _variant(layout_id).layout


def axes(layout_id: str) -> AxisSet:
    """The condition axes of a plant layout by its id."""
    return _variant(layout_id).axes


def _variant(layout_id: str) -> Variant:
    try:
        return _VARIANTS[layout_id]
    except KeyError:
        raise WmbenchError(f"unknown plant layout {layout_id!r}; known: "
                           f"{', '.join(_VARIANTS)}") from None
