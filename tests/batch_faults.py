"""A null-space objective that loses the worker process it runs in, for the batch tests.

It is the plain pseudo-inverse objective (phi = 0) with one side effect: in a process other
than the one that made it, it kills that process with SIGKILL, as a crash or the kernel's
out-of-memory killer would, either once in the whole batch (the first worker to get there,
marked by a file) or every time it reaches a given position (a target that always loses its
worker). The tests pickle it by value, so a worker needs no access to this folder.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np

from projik.solve.objectives import Objective


class LoseWorker(Objective):
    """phi = 0, and SIGKILL to a worker: once if ``marker`` (a file path) is not there yet
    (it is made first), or at every solution within 1e-6 m of ``position`` [m]."""

    name = "lose-worker"

    def __init__(self, marker: str | None = None, position=None):
        self.owner = os.getpid()
        self.marker = marker
        self.position = None if position is None else np.asarray(position, dtype=float)

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        if os.getpid() != self.owner and self._now(state):
            os.kill(os.getpid(), signal.SIGKILL)
        return 0.0, np.zeros(robot.dof)

    def _now(self, state) -> bool:
        if self.position is not None:
            return float(np.linalg.norm(state.placement[:3, 3] - self.position)) < 1e-6
        try:
            os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True


class MarkNode(Objective):
    """phi = 0, with two side effects in a Ray worker: every worker leaves an empty file
    named after its node in ``folder`` (so that a test sees which nodes took chunks), and
    each evaluation sleeps ``delay`` [s], ``slow_delay`` on the node ``slow`` (a node id),
    so that a chunk there is still running when that node is taken away. Outside Ray it is
    the plain objective."""

    name = "mark-node"

    def __init__(self, folder: str, delay: float = 0.0, slow: str | None = None,
                 slow_delay: float = 0.05):
        self.folder, self.delay, self.slow, self.slow_delay = folder, delay, slow, slow_delay

    def evaluate(self, robot, state, gain=1.0, pinv=None):
        import ray  # only in a Ray worker

        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()
            open(os.path.join(self.folder, node), "a").close()
            pause = self.slow_delay if node == self.slow else self.delay
            if pause > 0.0:
                time.sleep(pause)
        return 0.0, np.zeros(robot.dof)
