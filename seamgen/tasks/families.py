"""The registry of task families: name -> a pure function seed -> Task, with a one-line
summary and the parameter ranges the seed draws from (docs/tasks.md)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from seamgen.errors import CellError
from seamgen.tasks import arch, corner, ditch, loop, lprofile, panel
from seamgen.tasks.model import Task, check_seed


@dataclass(frozen=True)
class Family:
    name: str
    make: Callable[[int], Task]
    summary: str
    tool: str
    ranges: dict


FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("panel", panel.panel, "flat and curved panels, a hem flange along one edge, lying or standing", "gun",
           panel.RANGES),
    Family("loop", loop.loop, "closed loops round an opening (window, tailgate) with a flange turned down", "gun",
           loop.RANGES),
    Family("arch", arch.arch, "wheel-arch tub / inner panel corner behind a rolled lip", "cranked lance",
           arch.RANGES),
    Family("ditch", ditch.ditch, "roof ditches and channels (one or two), straight or along an arc", "gun",
           ditch.RANGES),
    Family("lprofile", lprofile.lprofile, "L-profile inside fillet over 0-2 steps (sill, rocker)", "gun",
           lprofile.RANGES),
    Family("corner", corner.corner, "hem flange round a sharp (mitred) or rounded panel corner", "gun",
           corner.RANGES),
)}


def family(name: str) -> Family:
    """The family called `name` (an unknown name is bad input, exit 2)."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise CellError(f"unknown task family {name!r} (families: {', '.join(FAMILIES)})", "--family") from None


def make_task(name: str, seed: int) -> Task:
    """The task of family `name` for `seed` (a pure function of the two)."""
    return family(name).make(check_seed(seed))
