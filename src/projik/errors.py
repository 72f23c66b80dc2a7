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


class PathFileError(ProjikError):
    """A CSV file (waypoints, targets) is malformed or cannot be read.

    The message reads ``FILE:LINE: column 'NAME': problem`` (the line and the column when
    the problem has one), so that a script can print it as its single ``error:`` line.

    Attributes:
        path: The file. line: 1-based line number, or ``None``. column: Column name(s),
            or ``None``. problem: What is wrong, without the location.
    """

    def __init__(self, path, problem: str, line: int | None = None,
                 column: str | None = None):
        self.path = str(path)
        self.problem = problem
        self.line = line
        self.column = column
        where = self.path + (f":{line}" if line is not None else "")
        if column is not None:
            label = "columns" if "," in column else "column"
            where += f": {label} '{column}'"
        super().__init__(f"{where}: {problem}")


class SceneFileError(ProjikError):
    """A scene file (TOML or YAML) is malformed or cannot be read.

    The message reads ``FILE: object 'NAME', field 'FIELD': problem`` (the object when the
    problem is inside one: its name, or ``#K`` for the K-th when it has no usable name).

    Attributes:
        path: The file. field: The field. problem: What is wrong. obj: The object, or
            ``None``.
    """

    def __init__(self, path, field: str, problem: str, obj: str | None = None):
        self.path = str(path)
        self.field = field
        self.problem = problem
        self.obj = obj
        where = f"object '{obj}', " if obj is not None else ""
        super().__init__(f"{self.path}: {where}field '{field}': {problem}")


class BatchError(ProjikError):
    """Some chunks of a batch failed twice (their worker was lost, or they raised); every
    other target was solved.

    Attributes:
        failed: The indices of the targets not solved, increasing.
        results: One entry per target, in order: its solution, or ``None`` for a failed one.
        causes: What ended each failed chunk, one line each.
    """

    def __init__(self, failed, results: list, causes: list[str]):
        self.failed = sorted(failed)
        self.results = results
        self.causes = list(causes)
        shown = ", ".join(_index_runs(self.failed))
        super().__init__(f"{len(self.failed)} of {len(results)} targets not solved: their "
                         f"chunks failed twice (targets {shown}; {self.causes[0]}); the "
                         "others are solved, in .results")


def _index_runs(indices: list[int]) -> list[str]:
    """Increasing indices as runs ``a-b`` (or ``a``)."""
    runs: list[list[int]] = []
    for i in indices:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return [f"{a}-{b}" if b > a else f"{a}" for a, b in runs]


class WorkerLost(ProjikError):
    """A forked worker process of a batch ended (killed, crashed) before it sent its chunk
    back: the chunk is solved again once elsewhere (:class:`BatchError` when it fails
    twice)."""


class FrameNotFound(ProjikError):
    """A frame name does not exist in the model; the message lists the frames that do."""

    def __init__(self, frame: str, available: list[str], source: str = "model"):
        self.frame = frame
        self.available = list(available)
        shown = ", ".join(self.available[:120]) + (" ..." if len(self.available) > 120 else "")
        super().__init__(f"frame '{frame}' not found in {source}; available frames: {shown}")


class UnknownRobot(ProjikError):
    """A robot name is neither a bundled robot nor an existing ``.toml``/``.urdf`` file."""


class DimensionError(ProjikError):
    """An array has the wrong shape (e.g. a configuration of the wrong length)."""


class InvalidParameter(ProjikError):
    """A numerical parameter is out of its domain (negative time step, NaN, ...)."""


class StateError(ProjikError):
    """A kinematic state is used for what it does not hold: Pinocchio's data was
    overwritten since it was computed, or it lacks the Hessian a computation needs."""


class StepError(ProjikError):
    """A step of the tracker could not be taken; the tracker's state is left as it was
    before the step.

    Attributes:
        status: Why, in one word: ``unreachable``, ``singular``, ``diverged``,
            ``joint_limit``, ``stalled`` or ``collision``.
        time: Time [s] of the target that could not be reached.
        result: What the failed step computed (e.g. the non-converged projection).
    """

    status = "failed"

    def __init__(self, message: str, time: float | None = None, result=None):
        self.time = time
        self.result = result
        super().__init__(message)


class ProjectionError(StepError):
    """The coordinate projection did not converge: the target is out of reach (the
    single-pose solver does not reach it either). Its subclass
    :class:`SingularityError` is the other reason a projection fails."""

    status = "unreachable"


class SingularityError(ProjectionError):
    """The coordinate projection did not converge although the target is within reach
    (the single-pose solver reaches it): the arm is at or near a singularity, where the
    tracker cannot follow the path. A :class:`ProjectionError` too, so that a caller that
    catches the projection's failure catches this one.

    Attributes:
        sigma_min: Smallest singular value of the task Jacobian at the posture the step
            started from [m/rad for position rows].
        manipulability: :math:`\\sqrt{\\det J J^T}` there.
    """

    status = "singular"

    def __init__(self, message: str, time: float | None = None, result=None,
                 sigma_min: float = float("nan"), manipulability: float = float("nan")):
        self.sigma_min = sigma_min
        self.manipulability = manipulability
        super().__init__(message, time, result)


class DivergenceError(StepError):
    """The integration produced a non-finite configuration (no projection to hold it)."""

    status = "diverged"


class JointLimitError(StepError):
    """The joints left free by the joint ranges cannot do the task.

    Attributes:
        joint: Name of the joint whose range stopped the task.
    """

    status = "joint_limit"

    def __init__(self, message: str, time: float | None = None, result=None,
                 joint: str | None = None):
        self.joint = joint
        super().__init__(message, time, result)


class StalledError(StepError):
    """The joint speed, acceleration and range limits do not let the path advance: the
    run was slowed to a stop (or far below the path's speed)."""

    status = "stalled"


class CollisionError(StepError):
    """The path would bring a collision pair (two links, or a link and a scene object)
    closer than the margin: no motion that reaches the target keeps every pair at least
    the margin apart.

    Attributes:
        first, second: The pair: a robot link, then the other link or the scene object.
        distance: Their distance [m] at the posture the step found without that pair held.
        margin: The margin the pair had to keep [m].
    """

    status = "collision"

    def __init__(self, message: str, time: float | None = None, result=None,
                 first: str = "", second: str = "", distance: float = float("nan"),
                 margin: float = float("nan")):
        self.first, self.second = first, second
        self.distance, self.margin = distance, margin
        super().__init__(message, time, result)


class ProjikWarning(UserWarning):
    """Root of the warnings projik issues (the command line prints each as one
    ``warning: ...`` line)."""


class MissingMeshWarning(ProjikWarning):
    """A mesh of a robot description cannot be found: the kinematic and dynamic model loads
    without it, and the viewer draws simple shapes instead."""


class PreflightError(ProjikError):
    """A run refused before it starts: a tolerance float64 cannot reach, more steps than
    memory can record, an output folder that cannot be created."""


class RetimingError(ProjikError):
    """A path cannot be retimed: no velocity limits, a geometric pass that stopped early,
    or no feasible time-optimal parameterization."""
