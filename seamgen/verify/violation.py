"""A verify violation: what went wrong, named at the motion statement (FILE:LINE) whose
interpolation produced the worst sample, and the order violations are printed in."""

from __future__ import annotations

import math
from dataclasses import dataclass

# printing order: root causes first
KIND_ORDER = ("frames", "unreachable", "configuration", "configuration flip", "tracking", "axis", "coverage",
              "speed", "bead", "slow", "collision", "nozzle", "self_collision", "clearance", "joint_limit", "velocity")


@dataclass(frozen=True)
class Violation:
    kind: str
    file: str
    line: int
    label: str  # the point's name as written ('' for an inline target)
    what: str  # e.g. "tracking error", "link_4 - body clearance"
    value: float
    limit: float
    unit: str
    t: float  # s, time of the worst sample in the interpretation
    detail: str = ""

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}" if self.line else self.file

    @property
    def message(self) -> str:
        """FILE:LINE: <point name>: <what> (<value> vs <limit>)"""
        u = f" {self.unit}" if self.unit else ""
        extra = f"; {self.detail}" if self.detail else ""
        return f"{self.where}: {self.label or '-'}: {self.what} ({_g(self.value)}{u} vs {_g(self.limit)}{u}){extra}"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "file": self.file, "line": self.line, "label": self.label, "what": self.what,
                "value": round(float(self.value), 4), "limit": round(float(self.limit), 4), "unit": self.unit,
                "t_s": round(float(self.t), 4), "message": self.message}


def _g(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) < 1e4 else f"{x:.0f}"


def in_printing_order(viol: list[Violation]) -> list[Violation]:
    """Root causes first (KIND_ORDER), within a kind the worst (value / limit) first, then by time."""
    order = {k: n for n, k in enumerate(KIND_ORDER)}

    def severity(x: Violation) -> float:
        if not math.isfinite(x.value):
            return -math.inf
        return -(abs(x.value) / x.limit) if x.limit else -abs(x.value)

    return sorted(viol, key=lambda x: (order.get(x.kind, len(order)), severity(x), x.t))
