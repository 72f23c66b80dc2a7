"""What the commands say on stderr while they work, on tqdm.

Two kinds of report, one reporter:

- :meth:`Progress.stage` names a part of a run (``run_trajectory.py``: tracking, writing
  figures ...). When the part is still running :attr:`Progress.after` seconds later and the
  reporter is enabled, one line ``projik: <what> ...`` goes to stderr; a part that finishes
  sooner prints nothing, so a fast run stays silent. The line is written through
  ``tqdm.write``, which keeps it clear of a bar on the same stream.
- :meth:`Progress.bar` is a counting bar (``solve_ik.py``'s batch: ``41/51 [00:01<00:00,
  40.1 targets/s, solved=40]``), a tqdm bar on stderr, or a silent stand-in when disabled.

The command line enables the stage lines only when stderr is a terminal
(:func:`stderr_is_terminal`): nothing is written to a pipe or a file.
"""

from __future__ import annotations

import sys
import threading

from tqdm import tqdm

#: A part of a run that lasts longer than this [s] is announced on a terminal's stderr.
PROGRESS_AFTER_S = 1.0


def stderr_is_terminal() -> bool:
    """Whether ``sys.stderr`` is a terminal (``False`` for a closed or odd stream)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class _SilentBar:
    """The stand-in of a disabled :meth:`Progress.bar`: takes the same calls, prints nothing."""

    def update(self, count: int = 1, **postfix) -> None:
        pass

    def close(self) -> None:
        pass


class _CountingBar:
    """A tqdm bar whose :meth:`update` also shows a few named counts beside the rate."""

    def __init__(self, total: int, unit: str):
        self._bar = tqdm(total=total, unit=unit, file=sys.stderr, dynamic_ncols=True,
                         mininterval=0.2)

    def update(self, count: int = 1, **postfix) -> None:
        if postfix:
            self._bar.set_postfix(postfix, refresh=False)
        self._bar.update(count)

    def close(self) -> None:
        self._bar.close()


class Progress:
    """Announces a part of a run once it has lasted longer than ``after`` seconds, and
    makes the counting bars of batches.

    :meth:`stage` names the part that starts now (and ends the previous one); when it is
    still running ``after`` seconds later, one line ``projik: <what> ...`` goes to stderr.
    Parts that finish sooner print nothing. A disabled reporter never prints a stage line.

    Args:
        enabled: Whether to print stage lines at all (the command line enables it on a
            terminal).
        after: Delay before a part is announced [s] (default :data:`PROGRESS_AFTER_S`).
    """

    def __init__(self, enabled: bool = False, after: float | None = None):
        self.enabled = enabled
        self.after = PROGRESS_AFTER_S if after is None else after
        self._timer: threading.Timer | None = None
        self._lock = threading.Lock()

    def stage(self, what: str) -> None:
        """Start the part ``what`` (ends the one before)."""
        self.done()
        if not self.enabled:
            return
        timer = threading.Timer(self.after, self._announce, args=(what,))
        timer.daemon = True
        with self._lock:
            self._timer = timer
        timer.start()

    def _announce(self, what: str) -> None:
        with self._lock:
            if self._timer is None or threading.current_thread() is not self._timer:
                return  # that part ended meanwhile
            self._timer = None
        tqdm.write(f"projik: {what} ...", file=sys.stderr)
        sys.stderr.flush()

    def done(self) -> None:
        """End the current part, if any."""
        with self._lock:
            timer, self._timer = self._timer, None
        if timer is not None:
            timer.cancel()

    @staticmethod
    def bar(total: int, enabled: bool = True, unit: str = "it"):
        """A counting bar of ``total`` items on stderr (a silent one when not ``enabled``).

        The bar has ``update(count, **counts)`` (``count`` more items done; ``counts`` shown
        beside the rate, e.g. ``solved=40``) and ``close()``.
        """
        return _CountingBar(total, unit) if enabled else _SilentBar()


#: The command line's reporter (disabled until a command enables it on a terminal).
PROGRESS = Progress()


__all__ = ["PROGRESS", "PROGRESS_AFTER_S", "Progress", "stderr_is_terminal"]
