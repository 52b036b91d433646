"""Generated tasks as cell folders on disk, made once and reused: what `seamgen pretrain`
trains and validates on (docs/learn.md, "Generalists").

A task folder is `$SEAMGEN_CACHE/tasks/v<generator version>/<family>-<seed>/` (default
cache ~/.cache/seamgen), written by `write_task` (atomically: a folder is complete or
absent). A seed whose task no placement lets the robot reach is remembered as such in
`<family>-<seed>.unreachable` (its one-line reason), so it is not tried again."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from seamgen.errors import PlacementError
from seamgen.files import atomic_write_text
from seamgen.runfolder import CELL
from seamgen.tasks.families import family, make_task
from seamgen.tasks.split import seeds_of
from seamgen.tasks.write import GENERATOR_VERSION, write_task


def tasks_root() -> Path:
    root = os.environ.get("SEAMGEN_CACHE") or str(Path.home() / ".cache" / "seamgen")
    return Path(root) / "tasks" / f"v{GENERATOR_VERSION}"


@dataclass(frozen=True)
class PoolTask:
    family: str
    seed: int
    cell: Path  # the task's cell.yaml

    @property
    def name(self) -> str:
        return f"{self.family}-{self.seed}"


def task_cell(name: str, seed: int, root: Path | None = None) -> Path | None:
    """The cell.yaml of task (family `name`, `seed`), written on first use; None when the
    task is unreachable for every placement."""
    root = Path(root) if root is not None else tasks_root()
    folder = root / f"{name}-{seed}"
    if (folder / CELL).is_file():
        return folder / CELL
    dead = root / f"{name}-{seed}.unreachable"
    if dead.is_file():
        return None
    try:
        write_task(make_task(name, seed), folder)
    except PlacementError as e:
        atomic_write_text(dead, f"{e}\n")
        return None
    return folder / CELL


def pool(families: list[str], split: str, per_family: int, root: Path | None = None,
         log=lambda s: None) -> tuple[list[PoolTask], list[str]]:
    """`per_family` reachable tasks of each family from the first seeds of `split`, and the
    names of the seeds skipped on the way (unreachable). Families interleave, so a short
    pool still covers every family."""
    for name in families:
        family(name)  # an unknown family is bad input before anything is written
    out, skipped = [], []
    per = {name: 0 for name in families}
    tried = {name: 0 for name in families}
    limit = 4 * per_family + 4  # seeds tried per family before giving up on it
    while any(per[n] < per_family and tried[n] < limit for n in families):
        for name in families:
            if per[name] >= per_family or tried[name] >= limit:
                continue
            seed = seeds_of(split, 1, tried[name])[0]
            tried[name] += 1
            cell = task_cell(name, seed, root)
            if cell is None:
                skipped.append(f"{name}-{seed}")
                continue
            per[name] += 1
            out.append(PoolTask(name, seed, cell))
            log(f"task {name}-{seed} ({split}): {cell.parent}")
    return out, skipped
