"""The bead: how much sealant lands per millimetre of seam, from the flow the dosing unit is
told to deliver, its lag, and the real TCP speed (seamgen.bead.model)."""

from seamgen.bead.model import Dosing, BeadProfile, simulate, signal_spans

__all__ = ["Dosing", "BeadProfile", "simulate", "signal_spans"]
