"""Reachability maps: which points of a plane the end effector reaches, and how well.

:func:`reachability_grid` solves the IK (:func:`projik.solve.batch.solve_many`) at every point of
a regular grid on an axis-aligned plane, as a position target or with a fixed orientation,
and records at each solution the manipulability :math:`\\sqrt{\\det(J J^T)}` (10) of the
task Jacobian (3 or 6 rows). :func:`plot_reachability` draws both as a two-panel figure
(matplotlib, Agg). ``scripts/reachability.py`` is the command line.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameter
from ..model.collision import CollisionSpec, scene_pairs, self_collision_pairs
from ..model.loading import load_robot
from ..model.scene import load_scene
from ..paths.targets import Target
from ..solve.batch import solve_many
from ..solve.ik import CLEARANCE
from ..solve.objectives import manipulability as jacobian_manipulability
from .interrupts import run_whole, signals_kept_from_children
from .parsing import Parser, finite_number, integer_at_least, positive_number, vector_type

PLANES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}


@dataclass(frozen=True)
class ReachabilityGrid:
    """Results on a grid of ``n x n`` points of a plane.

    Attributes:
        plane: ``"xy"``, ``"xz"`` or ``"yz"``.
        offset: Coordinate of the plane along the third axis [m].
        u, v: Grid coordinates along the plane's first and second axis [m], (n,) each.
        points: World positions of the targets [m], (n, n, 3), ``points[j, i]`` at
            ``(u[i], v[j])``.
        success: Whether the IK met the tolerances there, (n, n).
        manipulability: :math:`\\sqrt{\\det(J J^T)}` at the solution, NaN where not
            solved, (n, n) [m^3 for 3 rows].
        position_error: Best position residual [m], (n, n).
        q: Solutions [rad], (n, n, dof).
        task: ``"position"`` or ``"pose"``.
        in_collision: Where the IK found solutions, all closer than the clearance to the
            scene or to the robot's own body (solved with collision pairs), (n, n) bool;
            ``None`` without pairs.
    """

    plane: str
    offset: float
    u: np.ndarray
    v: np.ndarray
    points: np.ndarray
    success: np.ndarray
    manipulability: np.ndarray
    position_error: np.ndarray
    q: np.ndarray
    task: str
    in_collision: np.ndarray | None = None

    @property
    def reachable_fraction(self) -> float:
        return float(self.success.mean())


def manipulability(model, data, frame_id: int, q, rows: int) -> float:
    """:math:`\\sqrt{\\det(J J^T)}` of the world-aligned frame Jacobian's first ``rows``
    rows at ``q`` (10)."""
    return jacobian_manipulability(pin.computeFrameJacobian(
        model, data, q, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:rows])


def reachability_grid(robot_spec, plane: str = "xz", offset: float = 0.0,
                      centre=(0.0, 0.0), half_width: float = 1.0, resolution: int = 41,
                      rotation=None, workers: int = 1, backend: str = "processes",
                      **solver_options) -> ReachabilityGrid:
    """Solve the IK on a ``resolution x resolution`` grid of a plane.

    Args:
        robot_spec: A robot spec of :func:`projik.model.loading.load_robot` (a name, a file, ...).
        plane: ``"xy"``, ``"xz"`` or ``"yz"``.
        offset: Coordinate of the plane along the remaining axis [m].
        centre: Centre of the grid in the plane's coordinates [m].
        half_width: Half the side of the square grid [m].
        resolution: Points per side.
        rotation: ``None`` (position targets, 3 rows) or a (3, 3) orientation held at every
            point (6 rows).
        workers, backend: As in :func:`projik.solve.batch.solve_many`.
        **solver_options: Options of :class:`projik.solve.ik.IKSolver` (with
            ``collisions``, a point is reached only by a solution that keeps the
            ``clearance``; with several workers, give them as a
            :class:`~projik.model.collision.CollisionSpec`).
    """
    if plane not in PLANES:
        raise InvalidParameter(f"unknown plane {plane!r}; choose one of {', '.join(PLANES)}")
    if not (isinstance(resolution, int) and resolution >= 2):
        raise InvalidParameter(f"resolution must be an integer >= 2, got {resolution!r}")
    if not (half_width > 0 and math.isfinite(half_width)):
        raise InvalidParameter(f"half width must be a positive length [m], got {half_width!r}")
    a, b, c = PLANES[plane]
    u = np.linspace(centre[0] - half_width, centre[0] + half_width, resolution)
    v = np.linspace(centre[1] - half_width, centre[1] + half_width, resolution)
    points = np.zeros((resolution, resolution, 3))
    points[..., a] = u[None, :]
    points[..., b] = v[:, None]
    points[..., c] = offset
    flat = points.reshape(-1, 3)
    targets = [Target(p, rotation) for p in flat]
    robot = load_robot(robot_spec)
    sols = solve_many(robot if workers == 1 else robot_spec, targets, None, workers=workers,
                      backend=backend, **solver_options)
    rows = 3 if rotation is None else 6
    data = robot.model.createData()
    success = np.array([s.success for s in sols]).reshape(resolution, resolution)
    manip = np.array([manipulability(robot.model, data, robot.ee_frame_id, s.q, rows)
                      if s.success else math.nan for s in sols]).reshape(resolution, resolution)
    perr = np.array([s.position_error for s in sols]).reshape(resolution, resolution)
    q = np.array([s.q for s in sols]).reshape(resolution, resolution, -1)
    collided = None
    if solver_options.get("collisions") is not None:
        collided = np.array([s.status == "in collision" for s in sols]).reshape(
            resolution, resolution)
    return ReachabilityGrid(plane, float(offset), u, v, points, success, manip, perr, q,
                            "position" if rotation is None else "pose", collided)


def plot_reachability(grid: ReachabilityGrid, path: Path, title: str = "") -> Path:
    """Two panels, success and manipulability over the plane, as a PNG (Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    names = {"xy": ("x [m]", "y [m]"), "xz": ("x [m]", "z [m]"), "yz": ("y [m]", "z [m]")}
    xlabel, ylabel = names[grid.plane]
    du = (grid.u[1] - grid.u[0]) / 2
    dv = (grid.v[1] - grid.v[0]) / 2
    extent = (grid.u[0] - du, grid.u[-1] + du, grid.v[0] - dv, grid.v[-1] + dv)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.6), constrained_layout=True)
    ax = axes[0]
    ax.imshow(grid.success.astype(float), origin="lower", extent=extent,
              cmap=ListedColormap(["#d9d9d9", "#2b8cbe"]), vmin=0, vmax=1,
              interpolation="nearest")
    ax.set_title(f"reached: {100 * grid.reachable_fraction:.1f} % of "
                 f"{grid.success.size} points")
    ax2 = axes[1]
    masked = np.ma.masked_invalid(grid.manipulability)
    im = ax2.imshow(masked, origin="lower", extent=extent, cmap="viridis",
                    interpolation="nearest")
    ax2.set_facecolor("#f0f0f0")
    unit = "m$^3$" if grid.task == "position" else "m$^3$ rad$^3$"
    fig.colorbar(im, ax=ax2, label=f"manipulability $\\sqrt{{\\det JJ^T}}$ [{unit}]")
    ax2.set_title("manipulability at the solution")
    for a in axes:
        a.set_xlabel(xlabel)
        a.set_ylabel(ylabel)
        a.set_aspect("equal")
        a.plot([0.0], [0.0], marker="+", color="k", markersize=10, mew=1.5)
    if title:
        fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _replacing(path) as tmp:
        fig.savefig(tmp, dpi=150, format="png")
    plt.close(fig)
    return path


@contextlib.contextmanager
def _replacing(path: Path):
    """A temporary sibling of ``path`` to write, renamed to ``path`` when the block ends
    (removed if it fails: an interrupt never leaves half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_grid_csv(grid: ReachabilityGrid, path: Path, joint_names: list[str],
                   extra: dict[str, np.ndarray] | None = None) -> Path:
    """The grid as CSV, one row per point (written through a temporary file); ``extra``:
    more columns, by name, each an (n, n) array (NaN written as an empty cell)."""
    extra = extra or {}
    with io.StringIO(newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x", "y", "z", "success", "manipulability", "position_error_m",
                    *[f"q_{n}" for n in joint_names], *extra])
        for idx in np.ndindex(grid.success.shape):
            m = grid.manipulability[idx]
            more = ["" if math.isnan(v[idx]) else float(v[idx]) for v in extra.values()]
            w.writerow([*grid.points[idx].tolist(), int(grid.success[idx]),
                        "" if math.isnan(m) else m, grid.position_error[idx],
                        *grid.q[idx].tolist(), *more])
        with _replacing(path) as tmp:
            tmp.write_text(fh.getvalue(), newline="")
    return path


# ---------------------------------------------------------------------- command line
def build_parser():
    p = Parser(prog="reachability.py",
                description="Reachability map: solve the IK on a grid of a plane and draw "
                            "success and manipulability (PNG, plus a CSV of the grid).")
    p.add_argument("--robot", default="cobot7",
                   help="cobot7, panda, ur5, a .toml or a .urdf (with --ee) (default cobot7)")
    p.add_argument("--ee", default=None, help="end-effector frame of a .urdf robot")
    p.add_argument("--plane", choices=tuple(PLANES), default="xz",
                   help="plane of the grid (default xz)")
    p.add_argument("--offset", type=finite_number, default=0.0,
                   help="coordinate of the plane along the third axis [m] (default 0)")
    p.add_argument("--centre", type=vector_type(2, "--centre u,v [m]"), default=None,
                   help="centre of the grid in the plane [m] (default: 0 and the height of "
                        "the robot's shoulder in a vertical plane)")
    p.add_argument("--half-width", type=positive_number, default=None,
                   help="half the side of the grid [m] (default: 1.15 x the reach)")
    p.add_argument("--resolution", type=integer_at_least(2), default=41,
                   help="points per side (default 41)")
    p.add_argument("--rpy", type=vector_type(3, "--rpy roll,pitch,yaw [rad]"), default=None,
                   help="hold this orientation at every point (6-row pose task); default: "
                        "position only")
    p.add_argument("--tol", type=positive_number, default=1e-10,
                   help="position [m] and orientation [rad] tolerance (default 1e-10)")
    p.add_argument("--timeout", type=positive_number, default=0.02,
                   help="time budget per point [s] (default 0.02)")
    p.add_argument("--workers", type=integer_at_least(1), default=1, help="processes (default 1)")
    p.add_argument("--scene", type=Path, default=None, metavar="FILE",
                   help="world scene (TOML or YAML): a point counts as reached only by a "
                        "solution that keeps --clearance from it and (unless "
                        "--no-self-collision) between the robot's own links; the CSV gets "
                        "each solution's smallest distances")
    p.add_argument("--srdf", type=Path, default=None, metavar="FILE",
                   help="SRDF of the self-collision pairs to leave out (default: the one "
                        "beside the URDF); turns the self-collision check on")
    p.add_argument("--no-self-collision", action="store_true",
                   help="with --scene, check only the pairs with the scene")
    p.add_argument("--clearance", type=finite_number, default=CLEARANCE, metavar="M",
                   help="smallest distance [m] every checked pair keeps (default 0.01)")
    p.add_argument("--out", type=Path, default=Path("results/reachability/reachability.png"),
                   help="PNG to write; the grid goes to the same name with .csv "
                        "(default results/reachability/reachability.png)")
    return p


def _reach(robot) -> tuple[float, float]:
    """(reach estimate [m], shoulder height [m]): the largest distance from the second
    joint to the end effector over a few postures, and that joint's height."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    shoulder = 1 if model.njoints > 2 else 0
    reach, height = 0.0, 0.0
    for q in lo + (hi - lo) * rng.random((200, model.nq)):
        pin.framesForwardKinematics(model, data, q)
        base = data.oMi[shoulder + 1].translation if shoulder else np.zeros(3)
        height = float(base[2])
        reach = max(reach, float(np.linalg.norm(data.oMf[robot.ee_frame_id].translation
                                                - base)))
    return reach, height


def main(argv=None) -> int:
    """Entry point of ``scripts/reachability.py``: exit 0 done, 2 bad input (one ``error:``
    line), 130 (SIGINT) or 143 (SIGTERM) interrupted (nothing written: the map and its CSV
    are written whole at the end)."""
    warnings.filterwarnings("ignore", category=UserWarning)
    return run_whole(_run, build_parser().parse_args(argv))


def clearances(robot, grid: ReachabilityGrid, scene=None, srdf=None,
               self_collision: bool = True) -> dict:
    """The smallest self distance (``self_distance_m``, unless not ``self_collision``) and,
    with a :class:`~projik.model.scene.Scene`, scene distance (``scene_distance_m``) [m] of
    each solution of ``grid``, (n, n) arrays, NaN where the point was not reached."""
    kinds = {"self_distance_m": self_collision_pairs(robot, srdf)} if self_collision else {}
    if scene is not None:
        kinds["scene_distance_m"] = scene_pairs(robot, scene)
    out = {}
    for name, pairs in kinds.items():
        values = np.full(grid.success.shape, math.nan)
        for idx in zip(*np.nonzero(grid.success), strict=True):
            found = pairs.closest(robot, grid.q[idx])
            values[idx] = math.nan if found is None else found.distance
        out[name] = values
    return out


def _run(args) -> int:
    spec = args.robot if args.ee is None else (args.robot, args.ee)
    robot = load_robot(spec)
    scene = load_scene(args.scene) if args.scene is not None else None
    if args.srdf is not None and args.no_self_collision:
        raise InvalidParameter("--srdf gives the self-collision pairs; --no-self-collision "
                               "turns them off: use one or the other")
    checked = scene is not None or args.srdf is not None
    srdf = None if args.srdf is None else str(args.srdf.resolve())
    options = {"collisions": CollisionSpec(scene, srdf, not args.no_self_collision),
               "clearance": args.clearance} if checked else {}
    reach, height = _reach(robot)
    half = args.half_width or 1.15 * reach
    centre = args.centre or ((0.0, height) if args.plane != "xy" else (0.0, 0.0))
    rotation = None if args.rpy is None else pin.rpy.rpyToMatrix(*args.rpy)
    with signals_kept_from_children() if args.workers > 1 else contextlib.nullcontext():
        grid = reachability_grid(spec, args.plane, args.offset, centre, half,
                                 args.resolution, rotation, workers=args.workers,
                                 position_tolerance=args.tol, orientation_tolerance=args.tol,
                                 timeout=args.timeout, **options)
    task = "position" if rotation is None else "pose (fixed orientation)"
    title = (f"{robot.name}: {task} IK on the plane {args.plane}, "
             f"{'xyz'[PLANES[args.plane][2]]} = {args.offset:g} m, tol {args.tol:g}")
    png = plot_reachability(grid, args.out, title)
    extra = clearances(robot, grid, scene, srdf, not args.no_self_collision) if checked else {}
    if grid.in_collision is not None:
        extra["in_collision"] = grid.in_collision.astype(float)
    csv_path = write_grid_csv(grid, args.out.with_suffix(".csv"), robot.joint_names, extra)
    finite = grid.manipulability[np.isfinite(grid.manipulability)]
    print(f"projik: {robot.name}, {grid.success.size} points on the {args.plane} plane: "
          f"{int(grid.success.sum())} reached{' collision-free' if checked else ''} "
          f"({100 * grid.reachable_fraction:.1f} %)")
    if finite.size:
        print(f"  manipulability  min {finite.min():.4f}, max {finite.max():.4f}")
    if grid.in_collision is not None:
        print(f"  collision-free  every reached point keeps {args.clearance:g} m; "
              f"{int(grid.in_collision.sum())} more reached only in collision")
    for name, values in extra.items():
        if name == "in_collision":
            continue
        inside = int(np.sum(values < 0.0))
        what = "the scene" if name.startswith("scene") else "the robot's own body"
        print(f"  {inside} of the reached points have a solution inside {what}")
    print(f"  wrote {png} and {csv_path}")
    return 0
