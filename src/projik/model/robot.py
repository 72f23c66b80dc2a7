"""The kinematics layer: one :class:`Robot` owns a Pinocchio model and its data.

Pinocchio supplies everything kinematic and dynamic: the end-effector placement (eq. 2),
the frame Jacobian :math:`J` (eq. 4), :math:`\\dot J \\dot q` and :math:`\\dot J` (eq. 5),
the kinematic Hessian :math:`\\partial J / \\partial q` and the joint-space mass matrix
:math:`M(q)` (CRBA). Jacobians are *world-aligned* (``LOCAL_WORLD_ALIGNED``): linear rows
are the velocity of the end-effector origin in world axes [m/s per rad/s], angular rows the
angular velocity in world axes.

The hot path is :meth:`Robot.kinematics`, which runs the forward kinematics once and
returns a :class:`KinematicState`; the objectives, laws and correctors read that state
instead of calling Pinocchio again.

Pinocchio's data is scratch space that every call overwrites, and some quantities (the
kinematic Hessian, a point Jacobian, the collision distances) are read from it rather than
from the state. So a state knows what it holds (``complete``: every joint placement and
joint Jacobian at ``q`` is in the data; ``hessian_matrix``), the robot knows which state its
data holds (:attr:`Robot.current`), and every method that reads the data checks that it
holds the state it is given (:class:`~projik.errors.StateError` otherwise).

Loaders: :meth:`Robot.from_description` (a DH table, compiled to URDF in memory),
:meth:`Robot.from_toml`; :mod:`projik.model.loading` loads URDFs, the bundled robots and
arms inside bigger models (:func:`~projik.model.loading.load_robot`).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import _fast
from ..errors import DimensionError, FrameNotFound, ProjikError, StateError
from .description import RobotDescription, load_description
from .urdf import compiled_urdf

TASKS = ("position", "pose")
BUNDLED = ("cobot7", "panda")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_ndarray = np.ndarray
_WORLD = pin.ReferenceFrame.WORLD


class KinematicState:
    """Kinematic quantities of a robot at one configuration.

    Attributes:
        q: Configuration [rad].
        position: End-effector origin in the world [m], shape (3,).
        rotation: End-effector orientation in the world, shape (3, 3).
        placement: End-effector placement, the (4, 4) homogeneous matrix that ``position``
            and ``rotation`` view.
        jacobian: World-aligned frame Jacobian, shape (6, n): linear rows first.
        hessian_matrix: The kinematic Hessian of the world-aligned Jacobian as an (n, 6n)
            matrix, ``hessian_matrix[k, 6 i + r] = d J[r, i] / d q_k``, when requested (see
            :meth:`Robot.hessian_contraction`).
        complete: Whether the robot's data was filled with every joint placement and joint
            Jacobian at ``q`` (:meth:`Robot.kinematics`, :meth:`Robot.complete`); ``False``
            after a pass along the end-effector's chain only (``chain=True``,
            :meth:`Robot.state_of_pass`).
    """

    __slots__ = ("q", "placement", "jacobian", "hessian_matrix", "_hessian", "complete")

    def __init__(self, q, placement, jacobian, hessian_matrix=None, complete=False):
        self.q = q
        self.placement = placement  # the (4, 4) homogeneous matrix
        self.jacobian = jacobian
        self.hessian_matrix = hessian_matrix
        self._hessian = None
        self.complete = complete

    @property
    def position(self) -> np.ndarray:
        # a view made on request: the step itself reads the placement's floats
        return self.placement[:3, 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.placement[:3, :3]

    def error(self, target_floats: tuple) -> tuple[tuple[float, ...], float]:
        """The task error :math:`x_d - f(q)` and its norm at this state, as
        :func:`Robot.ee_error` gives them for the data (position [m], rotation vector [rad]).

        Args:
            target_floats: The target's position (3 floats) and, for a pose, its rotation
                matrix row by row (9 floats more).
        """
        R = self.placement[:3, :3].T.ravel() if len(target_floats) > 3 else None
        return _fast.error_floats(self.placement[:3, 3], R, target_floats)

    def task_jacobian(self, task: str) -> np.ndarray:
        """The (3, n) position or (6, n) pose Jacobian (views of :attr:`jacobian`)."""
        if task == "position":
            return self.jacobian[:3]
        _check_task(task)
        return self.jacobian

    @property
    def hessian(self) -> np.ndarray | None:
        """``hessian[:, i, k] = d J[:, i] / d q_k`` of the world-aligned Jacobian, (6, n, n),
        or ``None`` when the state was computed without ``hessian=True``."""
        if self._hessian is None and self.hessian_matrix is not None:
            n = self.jacobian.shape[1]
            self._hessian = self.hessian_matrix.reshape(n, n, 6).transpose(2, 1, 0).copy()
        return self._hessian


class Robot:
    """A robot arm: Pinocchio model, data and geometry, with the end-effector frame.

    Args:
        model: Pinocchio kinematic/dynamic model (revolute joints, ``nq == nv``).
        collision_model: Pinocchio geometry model of the collision shapes (may be empty).
        visual_model: Pinocchio geometry model of the visual shapes (may be empty).
        ee_frame: Name of the end-effector frame.
        nominal: Posture a run starts from before the first projection [rad].
        name: Human-readable name.
        description: The DH table the model was compiled from, when there is one.
        urdf: The URDF text or path the model was built from.
        package_dirs: Where ``package://`` meshes are found (for the viewer).

    The kinematics are computed one way: :meth:`kinematics` updates Pinocchio's data at
    ``q`` and returns the :class:`KinematicState`, which knows what the data holds; every
    other kinematic quantity is read at a state (:meth:`jdot_qdot`, :meth:`mass_matrix`,
    :meth:`inverse_mass_matrix`, :meth:`jacobian_time_variation`, :meth:`point_jacobian`,
    :meth:`hessian_contraction`). For iterates that are evaluated and dropped,
    :meth:`chain_pass` and :meth:`ee_error` make no state (:meth:`state_of_pass` makes
    one for the iterate that is kept). :meth:`ee_pose` is the one call on a raw ``q``.
    Pinocchio's data and its buffers are scratch space: private.

    Attributes:
        ee_error: ``ee_error(target_floats) -> (error, norm)``: the task error
            :math:`x_d - f(q)` of the end-effector placement now in the data (after
            :meth:`chain_pass` or :meth:`kinematics`), read without a copy
            (:func:`projik._fast.error_floats` bound to the data's placement: a callable
            attribute, so that the projection's every iterate makes no Python call for
            it). ``target_floats``: the target's position [m] (3 floats) and, for a pose,
            its rotation matrix row by row (9 floats more). Returns the position error [m]
            (3 floats) and, for a pose, the world rotation vector :math:`\\log(R_d R^T)`
            [rad] (3 more); ``norm`` is the position error norm [m], or the largest of it
            and the rotation angle [rad].
        base_frame: The frame the model's world is (the arm's base), when known.
        locked_joints: Joints of the original model locked out of this one, with their
            values [rad or m] (:mod:`projik.model.loading`).

    Raises:
        FrameNotFound: when ``ee_frame`` is not a frame of ``model``.
        ProjikError: when a joint has more coordinates than velocities (Pinocchio's
            continuous or floating joints; :func:`projik.model.loading.load_robot` converts or
            locks them).
    """

    def __init__(self, model: pin.Model, collision_model: pin.GeometryModel,
                 visual_model: pin.GeometryModel, ee_frame: str, nominal=None,
                 name: str | None = None, description: RobotDescription | None = None,
                 urdf: str | None = None, package_dirs: list[str] | None = None):
        if not model.existFrame(ee_frame):
            raise FrameNotFound(ee_frame, [f.name for f in model.frames], f"robot '{name}'")
        if model.nq != model.nv:
            odd = [f"{model.names[j]} ({model.joints[j].shortname()})"
                   for j in range(1, model.njoints) if model.joints[j].nq != model.joints[j].nv]
            raise ProjikError(f"robot '{name}' has nq={model.nq} != nv={model.nv} (joints "
                              f"{', '.join(odd)}); only revolute/prismatic chains are "
                              "supported: load URDFs with projik.model.loading.load_robot, which "
                              "makes continuous joints unbounded revolute ones and locks "
                              "floating bases")
        self.model = model
        self.data = model.createData()
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.collision_data = collision_model.createData()
        self.ee_frame = ee_frame
        self.ee_frame_id = model.getFrameId(ee_frame)
        self.ee_joint_id = model.frames[self.ee_frame_id].parentJoint
        self.name = name or model.name
        self.description = description
        self.urdf = urdf
        self.package_dirs = list(package_dirs or [])
        self.base_frame: str | None = None
        self.locked_joints: dict[str, float] = {}
        self._zero_v = np.zeros(model.nv)
        self._upper = np.triu(np.ones((model.nv, model.nv), dtype=bool))
        self._contraction: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # a live view of the end-effector placement in Pinocchio's data (the vector of frame
        # placements is allocated once, with the data)
        self._ee_placement = self.data.oMf[self.ee_frame_id]
        # live views of the end-effector's placement in the data: they change with every
        # pass, and reading them costs a fraction of a copy of the placement
        self._translation = self._ee_placement.translation
        self._rotation_columns = self._ee_placement.rotation.T.reshape(9)  # a view too
        # ee_error (see the class): the kernel bound to the views once
        self.ee_error = functools.partial(_fast.error_floats, self._translation,
                                          self._rotation_columns)
        # whether Pinocchio's Hessian buffer already is the (n, 6n) matrix (checked once)
        self._hessian_as_is = _hessian_layout() == "F"
        self._hessian_shape = (model.nv, 6 * model.nv)
        self._q_shape = (model.nq,)
        #: The state whose configuration Pinocchio's data holds, or ``None``.
        self.current: KinematicState | None = None
        self.nominal = (np.array(nominal, dtype=float) if nominal is not None
                        else pin.neutral(model))
        if self.nominal.shape != (model.nq,):
            raise DimensionError(f"nominal posture has shape {self.nominal.shape}, robot "
                                 f"'{self.name}' has {model.nq} joints")

    # ------------------------------------------------------------------ loaders
    @classmethod
    def from_description(cls, description: RobotDescription) -> Robot:
        """Compile a DH description to URDF and load it.

        The URDF beside the robot file is read instead when it was compiled from this very
        table (:func:`~projik.model.urdf.compiled_urdf`); otherwise it is compiled in memory.
        """
        xml = compiled_urdf(description)
        model = pin.buildModelFromXML(xml)
        collision = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
        visual = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL)
        model.armature = np.array([j.armature for j in description.joints])
        return cls(model, collision, visual, description.ee_frame, description.nominal,
                   description.name, description=description, urdf=xml)

    @classmethod
    def from_toml(cls, path: str | Path) -> Robot:
        """Load a robot file (``.toml``); raises :class:`~projik.errors.RobotFileError`."""
        return cls.from_description(load_description(path))

    # --------------------------------------------------------------- properties
    @property
    def dof(self) -> int:
        """Number of joints."""
        return self.model.nv

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits [rad, m for prismatic joints]; -inf for an unbounded joint."""
        return self.model.lowerPositionLimit.copy()

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits [rad, m for prismatic joints]; +inf for an unbounded joint."""
        return self.model.upperPositionLimit.copy()

    @property
    def joint_units(self) -> list[str]:
        """Unit of each joint coordinate: ``m`` for a prismatic joint, ``rad`` otherwise."""
        prismatic = ("JointModelPX", "JointModelPY", "JointModelPZ",
                     "JointModelPrismaticUnaligned")
        return ["m" if self.model.joints[j].shortname() in prismatic else "rad"
                for j in range(1, self.model.njoints)]

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint speed limits [rad/s]."""
        return self.model.velocityLimit.copy()

    @property
    def acceleration_limit(self) -> np.ndarray:
        """Joint acceleration limits [rad/s^2] from the robot file (``acceleration``);
        ``inf`` where none is given (URDF has no tag for them)."""
        if self.description is None:
            return np.full(self.model.nv, np.inf)
        return np.array([j.acceleration for j in self.description.joints], dtype=float)

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names[1:])

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise DimensionError(f"configuration has shape {q.shape}, robot '{self.name}' "
                                 f"expects ({self.model.nq},)")
        return q

    # --------------------------------------------------------------- kinematics
    def kinematics(self, q, hessian: bool = False, chain: bool = False) -> KinematicState:
        """Forward kinematics and the world-aligned Jacobian at ``q`` (and, optionally, its
        Hessian): Pinocchio's data is updated at ``q`` and the state says what it holds.

        Args:
            q: Configuration [rad], (n,).
            hessian: Also compute the kinematic Hessian (``computeJointKinematicHessians``,
                the same pass).
            chain: Only the end-effector's chain (``computeFrameJacobian``, cheaper): the
                state is not ``complete`` (no joint Jacobians in the data) until
                :meth:`complete`. Ignored with ``hessian``.

        Raises:
            DimensionError: when ``q`` is not an array of the robot's size.
        """
        if q.__class__ is not _ndarray or q.shape != self._q_shape:
            q = self._check_q(q)
        if chain and not hessian:
            return self.state_of_pass(q, self.chain_pass(q))
        model, data = self.model, self.data
        if hessian:  # kinematics, joint Jacobians and their Hessians in one pass
            pin.computeJointKinematicHessians(model, data, q)
        else:
            pin.computeJointJacobians(model, data, q)
        # getFrameJacobian also updates the frame's placement in the data (read here
        # through a live view, as a copy): no updateFramePlacement call
        J = pin.getFrameJacobian(model, data, self.ee_frame_id, _LWA)
        self.current = state = KinematicState(q, self._ee_placement.homogeneous, J, None,
                                              True)
        return self._attach_hessian(state) if hessian else state

    def chain_pass(self, q) -> np.ndarray:
        """The world-aligned end-effector Jacobian (6, n) at ``q``, in one pass along the
        end-effector's chain, without a state: for an iterate that is evaluated and
        dropped. Its task error is :meth:`ee_error` until the next pass; the data holds
        no state (:attr:`current` is ``None``) until :meth:`state_of_pass` makes the one
        it holds. Hot path: ``q`` is not validated."""
        self.current = None
        return pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id, _LWA)

    def state_of_pass(self, q, jacobian: np.ndarray) -> KinematicState:
        """The state of the last :meth:`chain_pass`, made when its iterate is kept: ``q``
        and ``jacobian`` must be that call's, and no pass may have come between (the
        placement is copied from the data)."""
        self.current = state = KinematicState(q, self._ee_placement.homogeneous, jacobian)
        return state

    def complete(self, state: KinematicState, hessian: bool = False) -> KinematicState:
        """Bring Pinocchio's data to what :meth:`kinematics` leaves at ``state.q`` (every
        joint placement and joint Jacobian) and, with ``hessian=True``, attach the
        kinematic Hessian. When the data already holds ``state`` complete, only the
        Hessian is computed, from the joint Jacobians there."""
        if hessian and state.complete and self.current is state:
            pin.computeJointKinematicHessians(self.model, self.data)
            return self._attach_hessian(state)
        if hessian:
            pin.computeJointKinematicHessians(self.model, self.data, state.q)
        else:
            pin.computeJointJacobians(self.model, self.data, state.q)
        state.complete = True
        self.current = state
        return self._attach_hessian(state) if hessian else state

    def require(self, state: KinematicState) -> None:
        """Check that Pinocchio's data holds the complete kinematics of ``state``, for a
        computation that reads the data rather than the state.

        Raises:
            StateError: when the data was overwritten since (another configuration, a
                call that takes a raw ``q``) or holds only the end-effector's chain.
        """
        if self.current is not state or not state.complete:
            raise StateError(
                "Pinocchio's data does not hold the complete kinematics of this state "
                + ("(only the end-effector's chain: call complete first)"
                   if self.current is state else
                   "(it was overwritten since: compute the state again with kinematics)"))

    def _attach_hessian(self, state: KinematicState) -> KinematicState:
        raw = pin.getFrameKinematicHessian(self.model, self.data, self.ee_frame_id, _LWA)
        state.hessian_matrix = (raw.reshape(self._hessian_shape) if self._hessian_as_is
                                else _hessian_matrix(raw))
        return state

    def hessian_contraction(self, state: KinematicState, G: np.ndarray,
                            scale: float = 1.0) -> np.ndarray:
        """:math:`g_k = s \\sum_{r,i} G_{ri}\\, \\partial J_{ri} / \\partial q_k` of the
        world-aligned Jacobian (``G`` with 3 rows: the position rows; 6 rows: all of them;
        ``s`` = ``scale``), as a new array.

        The gradient of any scalar :math:`s(J(q))` is this with :math:`G = \\partial s /
        \\partial J`, e.g. the manipulability gradient (10). One matrix-vector product with
        the Hessian as stored, without forming the (6, n, n) tensor.
        """
        if state.hessian_matrix is None:
            raise StateError("this state has no kinematic Hessian: compute it with "
                             "kinematics(q, hessian=True) or complete(state, True)")
        rows = G.shape[0]
        buffer = self._contraction.get(rows)
        if buffer is None:  # (n, 6) zeros; only the first ``rows`` columns are ever written
            full = np.zeros((self.model.nv, 6))
            buffer = self._contraction[rows] = (full[:, :rows], full.reshape(-1))
        buffer[0][:] = G.T
        # s H b, H.T being Fortran-ordered: no copy
        return _fast.dgemv(scale, state.hessian_matrix.T, buffer[1], 0.0, self._zero_v,
                           0, 1, 0, 1, 1, 0)

    def ee_pose(self, q) -> pin.SE3:
        """End-effector placement in the world (eq. 2) at ``q`` [rad] (validated), a copy."""
        q = self._check_q(q)
        self.current = None  # the data now holds the placements only
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).copy()

    def jdot_qdot(self, state: KinematicState, qdot: np.ndarray,
                  rows: int = 6) -> np.ndarray:
        """:math:`\\dot J(q, \\dot q)\\, \\dot q` of the world-aligned Jacobian (eq. 5) at a
        state this robot made (its ``q`` is trusted; ``qdot`` [rad/s] of shape (n,)).

        The classical (not spatial) acceleration of the end-effector origin at zero joint
        acceleration: (6,) linear [m/s^2] and angular [rad/s^2] parts, or (3,) the linear
        part (``rows=3``). Pinocchio's data keeps the joint placements and Jacobians of
        ``state`` (the same ``q``), so a state it held stays valid.
        """
        if qdot.__class__ is not _ndarray or qdot.shape != self._q_shape:
            qdot = self._check_q(qdot)
        pin.forwardKinematics(self.model, self.data, state.q, qdot, self._zero_v)
        a = pin.getFrameClassicalAcceleration(self.model, self.data, self.ee_frame_id, _LWA)
        return a.linear if rows == 3 else a.vector

    def jacobian_time_variation(self, state: KinematicState, qdot,
                                task: str = "pose") -> np.ndarray:
        """:math:`\\dot J(q, \\dot q)` of the world-aligned frame Jacobian at ``state`` and
        ``qdot`` [rad/s]: (3, n) for ``position``, (6, n) for ``pose`` (a new array)."""
        _check_task(task)
        qdot = self._check_q(qdot)
        if self.current is state:
            self.current = None
        pin.computeJointJacobiansTimeVariation(self.model, self.data, state.q, qdot)
        pin.updateFramePlacements(self.model, self.data)
        Jdot = pin.getFrameJacobianTimeVariation(self.model, self.data, self.ee_frame_id, _LWA)
        return Jdot[:3].copy() if task == "position" else Jdot.copy()

    def mass_matrix(self, state: KinematicState) -> np.ndarray:
        """Joint-space mass matrix :math:`M(q)` [kg m^2] at ``state``, symmetric (CRBA).
        CRBA leaves the joint Jacobians of the data alone: a state it held stays valid."""
        M = pin.crba(self.model, self.data, state.q)
        return np.where(self._upper, M, M.T)  # CRBA fills the upper triangle

    def inverse_mass_matrix(self, state: KinematicState) -> np.ndarray:
        """:math:`M(q)^{-1}` [1/(kg m^2)] at ``state``, symmetric: CRBA, then Pinocchio's
        sparse Cholesky factorization of :math:`M` and the inverse from it (a new array).
        CRBA leaves the joint Jacobians of the data alone: a state it held stays valid."""
        pin.crba(self.model, self.data, state.q)
        pin.cholesky.decompose(self.model, self.data)
        return pin.cholesky.computeMinv(self.model, self.data)

    def point_jacobian(self, state: KinematicState, joint_id: int, point) -> np.ndarray:
        """World (3, n) Jacobian of a point rigidly attached to joint ``joint_id``'s body, at
        ``state`` (which Pinocchio's data must hold complete: checked). ``point`` is given in
        world coordinates [m].
        """
        self.require(state)
        J = pin.getJointJacobian(self.model, self.data, joint_id, _LWA)
        r = np.asarray(point) - self.data.oMi[joint_id].translation
        return J[:3] - _skew(r) @ J[3:]

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, dof={self.dof}, ee_frame={self.ee_frame!r})"


def _hessian_matrix(H: np.ndarray) -> np.ndarray:
    """Pinocchio's (6, n, n) kinematic Hessian as the (n, 6n) matrix
    ``T[k, 6 i + r] = d J[r, i] / d q_k``.

    Pinocchio 3-4's binding hands the column-major Eigen tensor to numpy with C strides, so
    its raw buffer already is ``T``; :func:`_hessian_layout` checks once which layout this
    Pinocchio uses.
    """
    n = H.shape[2]
    if _hessian_layout() == "F":
        return H.reshape(n, 6 * n)
    return np.ascontiguousarray(np.asarray(H).transpose(2, 1, 0)).reshape(n, 6 * n)


@functools.cache
def _hessian_layout() -> str:
    """Compare Pinocchio's kinematic Hessian with the exact formula on a 3-joint chain.

    For revolute joints in WORLD axes, ``dS_i/dq_k = S_k x S_i`` (motion cross product) for
    ``k < i`` and zero otherwise, where ``S_i`` is the i-th Jacobian column.
    """
    model = pin.Model()
    parent = 0
    for i, axis in enumerate((pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX())):
        placement = pin.SE3(np.eye(3), np.array([0.1 * (i + 1), 0.05, 0.2]))
        parent = model.addJoint(parent, axis, placement, f"j{i}")
    data = model.createData()
    q = np.array([0.3, -0.7, 1.1])
    pin.computeJointJacobians(model, data, q)
    S = pin.getJointJacobian(model, data, parent, pin.ReferenceFrame.WORLD)
    pin.computeJointKinematicHessians(model, data)
    raw = pin.getJointKinematicHessian(model, data, parent, pin.ReferenceFrame.WORLD)
    exact = np.zeros((6, 3, 3))
    for i in range(3):
        for k in range(i):
            exact[:, i, k] = pin.Motion(S[:, k]).cross(pin.Motion(S[:, i])).vector
    if np.allclose(np.array(raw), exact, atol=1e-12):
        return "C"
    if np.allclose(np.asarray(raw).reshape(-1).reshape(raw.shape, order="F"), exact, atol=1e-12):
        return "F"
    raise ProjikError("cannot interpret Pinocchio's kinematic Hessian layout")


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _check_task(task: str) -> None:
    if task not in TASKS:
        raise ProjikError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
