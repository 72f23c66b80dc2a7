"""Exceptions raised by projik.

Every error the package raises on purpose derives from :class:`ProjikError`, so a caller
(or a command-line script) can catch one type and report a single clean line.
"""

from __future__ import annotations


class ProjikError(Exception):
    """Root of all projik errors."""


class RobotFileError(ProjikError):
    """A robot file (TOML) is malformed: missing or unknown key, wrong type, bad value.

    The message names the file, the joint (when the problem is inside a ``[[joints]]`` row)
    and the field.
    """

    def __init__(self, path: str, field: str, problem: str, joint: str | None = None):
        self.path = str(path)
        self.field = field
        self.joint = joint
        self.problem = problem
        where = f"joint '{joint}', " if joint is not None else ""
        super().__init__(f"{self.path}: {where}field '{field}': {problem}")


class FrameNotFound(ProjikError):
    """A frame name does not exist in the model; the message lists the frames that do."""

    def __init__(self, frame: str, available: list[str], source: str = "model"):
        self.frame = frame
        self.available = list(available)
        shown = ", ".join(self.available[:40]) + (" ..." if len(self.available) > 40 else "")
        super().__init__(f"frame '{frame}' not found in {source}; available frames: {shown}")


class UnknownRobot(ProjikError):
    """A robot name is neither a bundled robot nor an existing ``.toml``/``.urdf`` file."""


class DimensionError(ProjikError):
    """An array has the wrong shape (e.g. a configuration of the wrong length)."""


class InvalidParameter(ProjikError):
    """A numerical parameter is out of its domain (negative time step, NaN, ...)."""


class ProjectionError(ProjikError):
    """A projection did not converge; carries the result for inspection."""

    def __init__(self, message: str, result=None):
        self.result = result
        super().__init__(message)


class PreflightError(ProjikError):
    """A run refused before it starts: a tolerance float64 cannot reach, more steps than
    memory can record, an output folder that cannot be created."""


class RetimingError(ProjikError):
    """A path cannot be retimed: no velocity limits, a geometric pass that stopped early,
    or no feasible time-optimal parameterization."""
