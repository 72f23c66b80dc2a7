"""The figures and the animation of a ``run_trajectory.py`` run, and the processes that draw
them.

With two CPUs the four figures are drawn by a second process, forked before the tracking
(:func:`start_figure_worker`): it imports matplotlib and loads the robot while the first
one tracks the path, then takes the run and draws the figures while the first one writes
``trajectory.csv``, ``summary.json`` and ``animation.html``. It shares the drawing with a
third process of its own (:data:`HELPER_FIGURES`), forked once the run has arrived, so that
the figures take about half the time once the first process has written its files.
:class:`Visuals` hands the run over and collects the processes; without a second CPU it
draws the figures itself. :func:`live_view` plays a run in a live Meshcat viewer.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
import tempfile
import traceback
from pathlib import Path

from ..errors import ProjikError
from ..model.loading import load_robot
from .interrupts import ignore_signals
from .progress import PROGRESS

#: The figures the figure process hands to its helper process (about half of the drawing).
HELPER_FIGURES = ("joints",)


def can_fork() -> bool:
    """Whether a second process can share the work: POSIX fork and two CPUs for us."""
    if not hasattr(os, "fork"):
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except (AttributeError, OSError):
        return (os.cpu_count() or 1) >= 2


class Worker:
    """A forked child that runs one task, takes one job from the parent, and reports how
    it ended.

    ``task(receive)`` runs in the child; ``receive()`` blocks until the parent calls
    :meth:`send` (and returns the job) or :meth:`cancel` (and returns ``None``). The job
    travels as a pickle in a temporary file, so :meth:`send` never waits for the child.
    The child never returns into the caller's code: it leaves with ``os._exit`` (no atexit
    handlers, no second flush of inherited buffers). It ignores SIGINT and SIGTERM (a
    Ctrl-C reaches the whole process group): the parent cancels, reaps or kills it. What
    the task returns comes back pickled and :meth:`join` returns it; a
    :class:`~projik.errors.ProjikError` comes back as its message, an interrupt as such,
    anything else as its traceback: :meth:`join` raises them in the parent.

    Args:
        task: What the child does, called as ``task(receive)``.
        what: What the child does, for the message of a failure (``writing the figures``).
    """

    def __init__(self, task, what: str = "writing the figures"):
        self.what = what
        sys.stdout.flush()
        sys.stderr.flush()
        job_read, job_write = os.pipe()
        report_read, report_write = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the child
            os.close(job_write)
            os.close(report_read)
            self._run_child(task, job_read, report_write)
        os.close(job_read)
        os.close(report_write)
        self._job: int | None = job_write
        self._report = report_read
        self._file: str | None = None

    @classmethod
    def _run_child(cls, task, job_read: int, report_write: int) -> None:
        ignore_signals()  # Ctrl-C reaches the whole group: the parent decides what stops
        code, report = 0, b""
        try:
            value = task(lambda: cls._receive(job_read))
            if value is not None:
                report = b"R" + pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        except ProjikError as exc:
            code, report = 2, b"P" + str(exc).encode()
        except KeyboardInterrupt:
            code, report = 130, b"I"
        except BaseException:  # a bug: the parent shows its traceback
            code, report = 1, b"T" + traceback.format_exc().encode()
        finally:
            try:
                os.write(report_write, report)
                os.close(report_write)
            finally:
                os._exit(code)

    @staticmethod
    def _receive(fd: int):
        name = b""
        while chunk := os.read(fd, 4096):
            name += chunk
        os.close(fd)
        if not name:
            return None
        path = Path(name.decode())
        try:
            return pickle.loads(path.read_bytes())
        finally:
            path.unlink(missing_ok=True)

    def send(self, job) -> None:
        """Hand ``job`` to the child (raises if it cannot be pickled; then :meth:`cancel`)."""
        data = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        fd, name = tempfile.mkstemp(prefix="projik-job-", suffix=".pickle")
        self._file = name
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.write(self._job, name.encode())
        os.close(self._job)
        self._job = None

    def cancel(self) -> None:
        """Tell the child there is no job (it ends without doing anything)."""
        if self._job is not None:
            os.close(self._job)
            self._job = None

    def join(self):
        """Wait for the child; return what its task returned, or raise what it raised
        (ProjikError as such)."""
        self.cancel()
        chunks = []
        while chunk := os.read(self._report, 65536):
            chunks.append(chunk)
        os.close(self._report)
        _, status = os.waitpid(self.pid, 0)
        self.pid = 0
        self._cleanup()
        data = b"".join(chunks)
        if data.startswith(b"R") and os.waitstatus_to_exitcode(status) == 0:
            return pickle.loads(data[1:])
        report = data.decode(errors="replace")
        if report.startswith("P"):
            raise ProjikError(report[1:])
        if report.startswith("I"):
            raise KeyboardInterrupt
        if report.startswith("T"):
            raise RuntimeError(f"the process {self.what} failed:\n" + report[1:])
        if os.waitstatus_to_exitcode(status) != 0:
            raise ProjikError(f"the process {self.what} ended with status "
                              f"{os.waitstatus_to_exitcode(status)}")
        return None

    def wait(self) -> None:
        """Reap the child, ignoring how it ended: the caller is failing already. A child
        that has no job yet is killed (it has written nothing); one with a job finishes
        (it writes whole files only)."""
        if not self.pid:
            return
        if self._job is not None:
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
            self.cancel()
        with contextlib.suppress(OSError):
            os.close(self._report)
        with contextlib.suppress(OSError):
            os.waitpid(self.pid, 0)
        self.pid = 0
        self._cleanup()

    def stop(self) -> None:
        """Kill the child and reap it (for a child that writes nothing, e.g. one that only
        computes what :meth:`join` would return)."""
        if self.pid:
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
        self.wait()

    def _cleanup(self) -> None:
        if self._file is not None:
            Path(self._file).unlink(missing_ok=True)
            self._file = None


def draw_shared(write_figures, names, robot, job: dict) -> None:
    """Draw the figures of ``job`` in two processes: :data:`HELPER_FIGURES` in a forked
    helper, the others here; raise what either raised (this one's error first).

    Args:
        write_figures: :func:`projik.report.plots.write_figures`.
        names: All the figures to draw (:data:`projik.report.plots.FIGURES`).
        robot: The robot of the run.
        job: ``{"result", "out", "figures"}``: the run, the output folder and the keyword
            arguments of ``write_figures``.
    """
    def draw(only):
        write_figures(robot, job["result"], job["out"], only=only, **job["figures"])

    helper = Worker(lambda receive: draw(HELPER_FIGURES))
    helper.cancel()  # it needs no job: the run came with the fork
    try:
        draw([name for name in names if name not in HELPER_FIGURES])
    except BaseException:
        helper.wait()  # it has its job: it finishes the files it is writing
        raise
    helper.join()


def start_figure_worker(args, load=None) -> Worker | None:
    """Fork the process that will draw the figures, before the tracking starts.

    It imports matplotlib and loads the robot while this process tracks the path, then
    waits for the run and draws the four figures (with a helper of its own,
    :func:`draw_shared`) while this one writes trajectory.csv, summary.json and
    animation.html. ``None`` without figures to draw or a second CPU.

    Args:
        args: The parsed command line (``robot``, ``ee``, ``no_plots``).
        load: ``load()`` gives the robot of the run, as the command loads it (its base,
            its locked joints ...); default ``load_robot(args.robot, args.ee)``.
    """
    if args.no_plots or not can_fork():
        return None
    if load is None:
        def load():
            return load_robot(args.robot, args.ee)

    def task(receive):
        from ..report import plots  # matplotlib, imported while the parent tracks

        try:
            robot, failure = load(), None
        except BaseException as exc:  # the parent meets the same error and reports it
            robot, failure = None, exc
        job = receive()
        if job is None:
            return
        if failure is not None:
            raise failure
        draw_shared(plots.write_figures, plots.FIGURES, robot, job)

    return Worker(task)


class Visuals:
    """The figures and animation.html of a run.

    The figures are drawn by the process that :func:`start_figure_worker` forked, when
    there is one (:meth:`start` hands it the run), else here; :meth:`finish` writes the
    page and collects the figure process (raising what it raised); :meth:`abandon`, called
    after a failure here, reaps it.

    Args:
        args: The parsed command line (``no_plots``, ``no_html``).
        robot: The robot of the run.
        trajectory: The desired path (its ``name`` and :meth:`points` [m]).
        result: The run.
        baseline: The same run without projection, for ``error.png`` (or ``None``).
        obstacles: Obstacle spheres drawn in the figures and the page.
        out: The output folder.
        worker: The figure process (or ``None``: the figures are drawn here).
    """

    def __init__(self, args, robot, trajectory, result, baseline, obstacles, out,
                 worker: Worker | None = None):
        self.robot, self.result, self.out = robot, result, out
        self.plots = not args.no_plots and len(result.history) > 0
        self.html = not args.no_html and len(result.history) > 0
        self.points = trajectory.points(200)
        self.obstacles = obstacles
        self.scene_objects = list(getattr(args, "scene_objects", ()))  # drawn on the page
        c = result.config
        self.figure_args = dict(
            title=(f"{robot.name}, {trajectory.name} path, {c.level} level, "
                   f"W = {'M(q)' if c.weight == 'mass' else 'I'}"),
            trajectory_points=self.points, baseline=baseline, obstacles=obstacles,
            clearance=getattr(args, "clearance_profile", None))
        self.worker = worker

    def start(self) -> None:
        """Hand the run to the figure process (or tell it there is nothing to draw)."""
        if self.worker is None:
            return
        if not self.plots:
            self.worker.cancel()
            return
        try:
            self.worker.send({"result": self.result, "out": self.out,
                              "figures": self.figure_args})
        except Exception:  # cannot be pickled: draw them here instead
            self.worker.cancel()
            self.worker.join()
            self.worker = None

    def finish(self) -> None:
        """Write what this process writes, then collect the figure process."""
        if self.plots and self.worker is None:
            PROGRESS.stage("writing figures")
            from ..report.plots import write_figures  # matplotlib: only when drawn here

            write_figures(self.robot, self.result, self.out, **self.figure_args)
        if self.html:
            PROGRESS.stage("writing animation.html")
            from ..report.viewer import write_animation_html  # meshcat: only when written

            write_animation_html(self.robot, self.result, self.out / "animation.html",
                                 trajectory_points=self.points,
                                 obstacles=list(self.obstacles) + self.scene_objects)
        if self.worker is not None:
            PROGRESS.stage("writing figures")
            self.worker.join()  # interrupted, :meth:`abandon` still reaps it
            self.worker = None
        PROGRESS.done()

    def abandon(self) -> None:
        """Reap the figure process after a failure here (it finishes the files it writes)."""
        if self.worker is not None:
            self.worker.wait()
            self.worker = None


def live_view(args, robot, trajectory, result, obstacles) -> None:
    """``--viz``: play the run in a live Meshcat viewer (``args.speed``: playback speed)."""
    points = trajectory.points(200)
    PROGRESS.stage("starting the Meshcat server")
    from ..report.viewer import LiveViewer  # meshcat's server: only for --viz

    viewer = LiveViewer(robot)
    PROGRESS.done()
    print(f"meshcat: {viewer.url}", flush=True)
    interactive = sys.stdin is not None and sys.stdin.isatty()
    try:
        if interactive:  # give the user time to open the page before it plays
            input("open the URL in a browser, then press Enter to play ")
        viewer.play(result, speed=args.speed, trajectory_points=points,
                    obstacles=list(obstacles) + list(getattr(args, "scene_objects", ())))
        if interactive:
            input("press Enter to close the viewer ")
    except EOFError:
        pass
    finally:
        viewer.close()


__all__ = ["HELPER_FIGURES", "Visuals", "Worker", "can_fork", "draw_shared", "live_view",
           "start_figure_worker"]
