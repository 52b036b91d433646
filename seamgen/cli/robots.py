"""`seamgen robots`."""

from __future__ import annotations

from rich.table import Table

from seamgen.cli.show import out


def robots():
    """List the built-in robot names."""
    from seamgen.robots.library import BUILTINS

    t = Table("name", "robot")
    for name, (desc, _) in BUILTINS.items():
        t.add_row(name, desc)
    out.print(t)
    out.print("Also: a path to any 6-axis URDF, or a DH table in the cell file (robot: {dh: [...]}).")
