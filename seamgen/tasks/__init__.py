"""Seeded, procedural sealing tasks for training and testing a generalist policy
(docs/tasks.md): six families (panel, loop, arch, ditch, lprofile, corner), each a pure
function seed -> Task (body mesh, seams with normals, the generator's parameters, a
nominal placement in front of a KR 16), one writer of a task as a normal cell folder, and
the fixed split of the seeds (train / validation / test). The geometry kit of the example
cells (sheetmetal) lives here too."""

from seamgen.tasks.families import FAMILIES, Family, family, make_task
from seamgen.tasks.model import SeamSpec, Task
from seamgen.tasks.split import SPLITS, seeds_of, split_of
from seamgen.tasks.write import write_task

__all__ = ["FAMILIES", "SPLITS", "Family", "SeamSpec", "Task", "family", "make_task", "seeds_of", "split_of",
           "write_task"]
