"""read_targets checks all rows at once and makes the targets from the checked arrays: the
same targets as one row at a time (Target.from_quaternion, rpyToMatrix), and, for a bad
row far down a long file, the same error naming that row's line."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from projik.errors import PathFileError
from projik.paths.targetfiles import read_targets
from projik.paths.targets import Target

ROWS = 3000


def _file(tmp_path, header, rows):
    path = tmp_path / "targets.csv"
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r)
                                             for r in rows) + "\n")
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(5)


def test_quaternion_rows_give_the_targets_of_one_row_at_a_time(tmp_path, rng):
    p = rng.uniform(-2, 2, (ROWS, 3))
    q = rng.normal(size=(ROWS, 4)) * rng.choice([1e-200, 1.0, 1e200], (ROWS, 1))
    targets, orientation = read_targets(_file(tmp_path, "x,y,z,qw,qx,qy,qz",
                                              np.hstack([p, q])))
    assert orientation == ["qw", "qx", "qy", "qz"] and len(targets) == ROWS
    for t, pi, qi in zip(targets, p, q, strict=True):
        alone = Target.from_quaternion(pi, qi / np.max(np.abs(qi)))
        assert np.array_equal(t.position, pi)
        assert np.abs(t.rotation - alone.rotation).max() < 1e-14
        assert not t.velocity.any() and not t.acceleration.any()
        assert t.floats[:3] == tuple(pi.tolist())
        assert not t.position.flags.writeable and not t.rotation.flags.writeable


def test_rpy_and_position_rows(tmp_path, rng):
    p = rng.uniform(-2, 2, (ROWS, 3))
    a = rng.uniform(-3, 3, (ROWS, 3))
    targets, _ = read_targets(_file(tmp_path, "x,y,z,roll,pitch,yaw", np.hstack([p, a])))
    assert all(np.array_equal(t.rotation, pin.rpy.rpyToMatrix(*ai))
               for t, ai in zip(targets, a, strict=True))
    targets, orientation = read_targets(_file(tmp_path, "x,y,z", p))
    assert orientation == [] and all(t.rotation is None for t in targets)


@pytest.mark.parametrize("bad, expected", [
    ((0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0), "a quaternion of zero norm"),
    ((2e6, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0), "at most 1e+06"),
])
def test_the_first_bad_row_is_named(tmp_path, rng, bad, expected):
    rows = np.hstack([rng.uniform(-1, 1, (ROWS, 3)), np.tile([1.0, 0, 0, 0], (ROWS, 1))])
    rows[2500] = bad
    rows[2700] = bad
    with pytest.raises(PathFileError) as caught:
        read_targets(_file(tmp_path, "x,y,z,qw,qx,qy,qz", rows))
    assert expected in str(caught.value) and ":2502:" in str(caught.value)
