"""Error types. Every user-facing failure is a SeamgenError: the CLI prints it as one line
on stderr, without a traceback, and exits with its `exit_code`: 2 for bad input (the
default), 1 for a failed quality gate (e.g. PlacementError, a MotionError)."""

from __future__ import annotations

from pathlib import Path


class SeamgenError(Exception):
    """Root of all seamgen errors. `where` names the file, line or field at fault."""

    exit_code = 2

    def __init__(self, message: str, where: str | Path | None = None):
        self.message = message
        self.where = str(where) if where is not None else None
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


class InputFileError(SeamgenError):
    """A file is missing, unreadable or malformed."""


class MeshError(InputFileError):
    """A body or link mesh cannot be used."""


class SeamError(InputFileError):
    """A seam CSV row or polyline is invalid."""


class CellError(SeamgenError):
    """The cell description is invalid (bad key, bad value, unknown robot)."""


class RobotError(SeamgenError):
    """A robot model cannot be built (URDF, DH table, built-in name)."""


class UnreachableError(SeamgenError):
    """The seam cannot be reached by the robot at all (no IK solution anywhere)."""


class RunFolderError(SeamgenError):
    """A run folder is missing or lacks the files a command needs."""


class PolicyError(SeamgenError):
    """A policy bundle or training checkpoint cannot be used (stale, corrupt, incompatible)."""


class ProgramError(InputFileError):
    """A robot program cannot be read back: `where` is FILE:LINE of the offending line."""


class PlacementError(SeamgenError):
    """No placement of the body lets the robot reach every seam sample (a quality gate: exit 1)."""

    exit_code = 1
