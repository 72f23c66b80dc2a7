"""Interruptions and busy outputs of the commands: SIGINT and SIGTERM as one interruption,
the lock of an output folder or file, numpy's warnings kept off stderr.

:data:`SIGNALS` turns SIGTERM into the same :class:`KeyboardInterrupt` as Ctrl-C (SIGINT)
and remembers the first signal that came, so that a command can end an interrupted run
with what it has and exit with :meth:`Signals.exit_code` (128 + the signal number: 130
for SIGINT, 143 for SIGTERM). A signal that the parent process ignores (``nohup``, a
shell's background job) stays ignored.

:class:`OutputLock` is an advisory lock (``flock``) on a file: the ``.projik.lock`` of an
output folder, or a batch's output file itself. It is released when the process ends,
however it ends, so the lock of a run that was killed is taken over by the next run; a
run that finds it held refuses with :class:`OutputBusy`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings
from pathlib import Path

import numpy as np

from ..errors import ProjikError

try:  # POSIX; elsewhere the outputs are not locked
    import fcntl
except ImportError:  # pragma: no cover - projik's commands run on POSIX
    fcntl = None

#: The name of the lock file in a ``run_trajectory.py`` output folder.
LOCK_NAME = ".projik.lock"

#: The signals that end a run with what it has.
HANDLED = (signal.SIGINT, signal.SIGTERM)


class Signals:
    """SIGINT and SIGTERM as one :class:`KeyboardInterrupt`, and which one came first.

    Attributes:
        received: The number of the first signal that came, or ``None``.
    """

    def __init__(self):
        self.received: int | None = None

    @contextlib.contextmanager
    def handling(self):
        """Handle SIGINT and SIGTERM in this process while the block runs, then put the
        handlers back. A signal that is ignored here (inherited ``SIG_IGN``) stays
        ignored; outside the main thread nothing is installed."""
        self.received = None
        saved = {}
        if threading.current_thread() is threading.main_thread():
            for signum in HANDLED:
                handler = signal.getsignal(signum)
                if handler is not signal.SIG_IGN:
                    saved[signum] = handler
                    signal.signal(signum, self._handle)
        try:
            yield self
        finally:
            for signum, handler in saved.items():
                signal.signal(signum, handler if handler is not None else signal.SIG_DFL)

    def _handle(self, signum, frame) -> None:
        if self.received is None:
            self.received = signum
        raise KeyboardInterrupt

    def note(self) -> None:
        """Record an interrupt that came as a plain :class:`KeyboardInterrupt` (a
        handler other than ours raised it) as SIGINT."""
        if self.received is None:
            self.received = signal.SIGINT

    @property
    def name(self) -> str:
        """``SIGINT`` or ``SIGTERM`` (``SIGINT`` when none came)."""
        return signal.Signals(self.received or signal.SIGINT).name

    def exit_code(self) -> int:
        """128 + the signal's number: 130 for SIGINT (Ctrl-C), 143 for SIGTERM."""
        return 128 + int(self.received or signal.SIGINT)

    def check(self) -> None:
        """Raise :class:`KeyboardInterrupt` if a signal came (for a part of a run that
        caught the interrupt itself and returned, e.g. a tracking loop)."""
        if self.received is not None:
            raise KeyboardInterrupt


#: The commands' signal state (handled while each command's ``main`` runs).
SIGNALS = Signals()


@contextlib.contextmanager
def signals_kept_from_children():
    """SIGINT and SIGTERM blocked in this thread while the block runs (``--workers``).

    The processes started meanwhile (joblib's workers) inherit the blocked signals, so a
    Ctrl-C, which reaches the whole process group, does not end them in the middle of
    their start with a traceback of their own: this process stops them. This process
    still takes the signals at once: a thread started before the blocking, which waits
    for the block to end, receives them, and the handler raises
    :class:`KeyboardInterrupt` in this thread as usual."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    done = threading.Event()
    catcher = threading.Thread(target=done.wait, name="projik-signals", daemon=True)
    catcher.start()
    before = signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
        done.set()


def ignore_signals() -> None:
    """Ignore SIGINT and SIGTERM in this process (a forked helper: its parent decides when
    it stops)."""
    for signum in HANDLED:
        signal.signal(signum, signal.SIG_IGN)


class OutputBusy(ProjikError):
    """Another running command holds the lock of this output."""


class OutputLock:
    """An exclusive, non-blocking ``flock`` on ``path``, which holds the owner's pid.

    Args:
        path: The lock file (created), or a batch's output file (opened without
            truncation).
        what: What is locked, for the message (``the output folder results/linear``).
        remove: Remove the lock file on :meth:`release` (a folder's ``.projik.lock``).
    """

    def __init__(self, path: Path, what: str, remove: bool = False):
        self.path, self.what, self.remove = Path(path), what, remove
        self.fd: int | None = None

    def acquire(self, write_pid: bool = True) -> OutputLock:
        """Take the lock; raise :class:`OutputBusy` (naming the pid that holds it) when a
        running process has it. A lock left by a process that died is free."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = self._owner(fd)
                os.close(fd)
                raise OutputBusy(f"{self.what} is in use by another run{owner}; wait for it "
                                 "to end or choose another output") from None
            if self._same_file(fd):
                break
            os.close(fd)  # it was removed by its last owner meanwhile: take the new one
        self.fd = fd
        if write_pid:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        return self

    def _same_file(self, fd: int) -> bool:
        try:
            return os.path.samestat(os.fstat(fd), os.stat(self.path))
        except FileNotFoundError:
            return False

    @staticmethod
    def _owner(fd: int) -> str:
        with contextlib.suppress(OSError, ValueError):
            text = os.pread(fd, 32, 0).decode().strip()
            if text.isdigit():
                return f" (pid {int(text)})"
        return ""

    def release(self) -> None:
        """Give the lock up (and remove a folder's lock file)."""
        if self.fd is None:
            return
        if self.remove:
            with contextlib.suppress(OSError):
                self.path.unlink()
        os.close(self.fd)
        self.fd = None


@contextlib.contextmanager
def quiet_numerics():
    """numpy's floating-point warnings off, and any other warning as one ``warning:``
    line on stderr, for a command's run: a diverging run is reported by its status, and
    a command's stderr holds its own lines only. Worker processes started meanwhile
    (``--workers``) inherit ``PYTHONWARNINGS=ignore::RuntimeWarning`` unless it is set."""
    before = os.environ.get("PYTHONWARNINGS")
    if before is None:
        os.environ["PYTHONWARNINGS"] = "ignore::RuntimeWarning"
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            warnings.showwarning = _one_line
            yield
    finally:
        if before is None:
            os.environ.pop("PYTHONWARNINGS", None)


def run_whole(run, args) -> int:
    """``run(args)`` for a command whose output is written whole at the end (a map, an
    SRDF): its exit code, or, for bad input or a file that cannot be read or written
    (:class:`~projik.errors.ProjikError`, ``OSError``), one ``error:`` line and 2, and for
    SIGINT or SIGTERM one ``error:`` line saying that nothing was written, and 130 or 143.
    numpy's warnings stay off stderr meanwhile (:func:`quiet_numerics`)."""
    with quiet_numerics(), SIGNALS.handling():
        try:
            return run(args)
        except (ProjikError, OSError) as exc:
            sys.stderr.write(f"error: {exc}\n")
            return 2
        except KeyboardInterrupt:
            SIGNALS.note()
            sys.stderr.write(f"error: interrupted by {SIGNALS.name}; nothing was written\n")
            return SIGNALS.exit_code()


def _one_line(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    (file or sys.stderr).write(f"warning: {text}\n")


__all__ = ["HANDLED", "LOCK_NAME", "SIGNALS", "OutputBusy", "OutputLock", "Signals",
           "ignore_signals", "quiet_numerics", "run_whole", "signals_kept_from_children"]
