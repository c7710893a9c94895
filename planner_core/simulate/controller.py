"""Whole-body inverse-dynamics QP (proxsuite) that tracks the plan with balance feedback.

Unknowns x = [a (nv), contact forces]: a sole in contact carries a 3-D force at each of its four
corner points (so its centre of pressure stays within the corners' rectangle), a hand a 3-D force
at the point where it touched. Subject to the floating-base rows of the dynamics M a + h = J_c^T f
(the base is unactuated), every force in
its friction cone (8-facet inner pyramid at friction_fraction μ, normal force ≥ 0, a loaded hand's
≥ options.hand_press), and the joint
torques τ = M_j a + h_j - J_cj^T f within the limits. It minimises, weighted (options.Gains):
the contacts at rest (J_c a + J̇_c v = -contact_kd v_c: a task of high weight rather than a
constraint, so that the QP stays feasible when the torque limits cannot hold a contact, e.g. G1's
5 N·m wrists under a hand force); centroidal momentum rate to the plan's plus PD on the centre of
mass and angular momentum; pelvis
orientation; every joint to the plan's q, v, a; swing soles (6-D) and free hands (3-D) to the plan's
frames; contact wrenches to the plan's. The torques it returns are clipped to the limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import proxsuite

from ..sequence import FEET, HANDS
from .kinematics import LOCAL, LWA, ControlModel, frame_jacobian, point_jacobian, tangent_basis
from .options import SimulateOptions
from .reference import Sample

FACETS = 8
_DIRECTIONS = np.array([[np.cos(a), np.sin(a)] for a in 2 * np.pi * np.arange(FACETS) / FACETS])
INFINITY = 1e20


@dataclass(frozen=True, eq=False)
class ActiveContact:
    """A contact the controller uses: frame, surface normal and μ, and the force points (in the
    contact joint's frame for hands; the sole frame's corners for feet). `load` in (0, 1]: the
    contact's normal force is capped at load × the robot's weight while it is being loaded after
    touchdown (1: no cap)."""

    frame: str
    normal: np.ndarray
    mu: float
    point: np.ndarray | None = None
    load: float = 1.0


@dataclass(frozen=True, eq=False)
class Command:
    tau: np.ndarray          # N·m, actuated joints, clipped to the limits
    forces: dict             # frame -> planned-convention wrench (world axes, about the frame's origin)
    status: str              # proxsuite's status
    iterations: int


@dataclass
class _Problem:
    """Least-squares rows and constraints under construction (x = [a, f])."""

    n: int
    H: np.ndarray
    g: np.ndarray

    def task(self, A: np.ndarray, b: np.ndarray, weight: float, columns: slice) -> None:
        """Add weight ||A x[columns] - b||² to the cost."""
        self.H[columns, columns] += weight * A.T @ A
        self.g[columns] -= weight * A.T @ b

    def diagonal(self, targets: np.ndarray, weight: float, columns: slice) -> None:
        """Add weight ||x[columns] - targets||² (a task on the variables themselves)."""
        index = np.arange(self.n)[columns]
        self.H[index, index] += weight
        self.g[index] -= weight * targets


def _point_forces_to_wrench(arms: np.ndarray) -> np.ndarray:
    """6×3k map from k stacked 3-D point forces at `arms` (k×3, from a reference point) to their
    wrench [force; moment] about that point."""
    k = len(arms)
    out = np.zeros((6, 3 * k))
    out[:3] = np.tile(np.eye(3), k)
    x, y, z = arms.T
    moment = out[3:].reshape(3, k, 3)          # moment[:, i, :] = skew(arms[i])
    moment[0, :, 1], moment[0, :, 2] = -z, y
    moment[1, :, 0], moment[1, :, 2] = z, -x
    moment[2, :, 0], moment[2, :, 1] = -y, x
    return out


def _pd(kp: float, kd: float, error: np.ndarray, velocity_error: np.ndarray) -> np.ndarray:
    return kp * error + kd * velocity_error


class WholeBodyController:
    """One QP per call of `command` (see the module docstring). Not thread-safe: one per rollout."""

    def __init__(self, control: ControlModel, torque_limit: np.ndarray, options: SimulateOptions):
        self.control, self.model = control, control.model
        self.data, self.reference_data = self.model.createData(), self.model.createData()
        self.torque_limit = np.asarray(torque_limit, dtype=float)
        self.options, self.gains = options, options.gains
        self.mass = float(pin.computeTotalMass(self.model))
        self.weight = self.mass * float(np.linalg.norm(self.model.gravity.linear))   # N
        self._solvers = {}     # one proxsuite QP per problem size, warm-started from its last solution
        self._cones = {}       # friction-pyramid rows per (normal, μ, force size)
        self._lower = np.tril_indices(self.model.nv, -1)

    # -- kinematics of the measured and the planned state ------------------------------------
    def _update(self, q: np.ndarray, v: np.ndarray, sample: Sample) -> None:
        """Kinematics, M, h, the centroidal map and its drift at (q, v); the plan's frames and
        momentum at the sample. (computeCentroidalMapTimeVariation costs 40x ccrba plus a
        momentum-rate pass at a = 0, which gives the same drift: measured 166 µs against 13 µs.)"""
        model, data, ref = self.model, self.data, self.reference_data
        zero = np.zeros(model.nv)
        pin.forwardKinematics(model, data, q, v, zero)
        pin.computeJointJacobians(model, data)
        pin.updateFramePlacements(model, data)
        pin.crba(model, data, q)
        data.M[self._lower] = data.M.T[self._lower]          # crba fills the upper triangle
        pin.nonLinearEffects(model, data, q, v)
        pin.ccrba(model, data, q, v)
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, zero)   # data.dhg = dAg v
        pin.computeCentroidalMomentumTimeVariation(model, ref, sample.q, sample.v, sample.a)
        pin.updateFramePlacements(model, ref)

    # -- the QP's pieces ---------------------------------------------------------------------
    def _contact_blocks(self, contacts, v: np.ndarray):
        """Per contact: J_c^T (nv×3k) of its stacked point forces (world axes), its motion constraint
        (rows, right-hand side: at rest but for contact_kd times its velocity) and the map from its
        point forces to the wrench about its planned frame's origin (6×3k)."""
        model, data, control, kd = self.model, self.data, self.control, self.gains.contact_kd
        blocks = []
        for contact in contacts:
            origin = data.oMf[control.planned_frame[contact.frame]].translation
            if contact.frame in FEET:
                sole = control.sole_frame[contact.frame]
                placement = data.oMf[sole]
                motion = pin.getFrameJacobian(model, data, sole, LOCAL)
                drift = pin.getFrameAcceleration(model, data, sole, LOCAL).vector
                velocity = motion @ v
                arms = control.corners[contact.frame] @ placement.rotation.T        # corner - sole centre, world
                to_sole = _point_forces_to_wrench(arms)
                world = np.vstack([placement.rotation @ motion[:3], placement.rotation @ motion[3:]])
                jacobian_t = world.T @ to_sole
                shift = np.eye(6)
                shift[3:, :3] = pin.skew(placement.translation - origin)
                wrench = shift @ to_sole
            else:
                joint = control.contact_joint[contact.frame]
                motion, drift = point_jacobian(model, data, joint, contact.point)
                velocity = motion @ v
                jacobian_t = motion.T
                wrench = np.vstack([np.eye(3), pin.skew(data.oMi[joint].act(contact.point) - origin)])
            blocks.append((jacobian_t, motion, -drift - kd * velocity, wrench))
        return blocks

    def _momentum_task(self, problem: _Problem, v: np.ndarray) -> None:
        data, ref, gains = self.data, self.reference_data, self.gains
        momentum = data.Ag @ v
        target = ref.dhg.vector.copy()
        com_error = ref.com[0] - data.com[0]
        linear_error = ref.hg.linear - momentum[:3]
        target[:3] += self.mass * gains.com_kp * com_error + gains.com_kd * linear_error
        target[3:] += gains.angular_momentum_kd * (ref.hg.angular - momentum[3:])
        drift = data.dhg.vector
        nv = self.model.nv
        problem.task(data.Ag[:3], target[:3] - drift[:3], gains.w_momentum / self.mass ** 2, slice(0, nv))
        problem.task(data.Ag[3:], target[3:] - drift[3:], gains.w_angular / self.mass ** 2, slice(0, nv))

    def _joint_tasks(self, problem: _Problem, q: np.ndarray, v: np.ndarray, sample: Sample) -> None:
        gains, nv = self.gains, self.model.nv
        error = pin.difference(self.model, q, sample.q)
        base_rotation = self.data.oMi[1].rotation
        omega_error = base_rotation.T @ self.reference_data.oMi[1].rotation @ sample.v[3:6] - v[3:6]
        base = sample.a[3:6] + _pd(gains.base_kp, gains.base_kd, error[3:6], omega_error)
        problem.diagonal(base, gains.w_base, slice(3, 6))
        joints = sample.a[6:] + _pd(gains.posture_kp, gains.posture_kd, error[6:], sample.v[6:] - v[6:])
        problem.diagonal(joints, gains.w_posture, slice(6, nv))
        problem.diagonal(np.zeros(nv), gains.w_regularisation, slice(0, nv))

    def _frame_task(self, problem: _Problem, frame: int, target_offset: np.ndarray, rotation: bool,
                    kp: float, kd: float, weight: float) -> None:
        model, data, ref = self.model, self.data, self.reference_data
        J, drift = frame_jacobian(model, data, frame)
        velocity = pin.getFrameVelocity(model, data, frame, LWA).vector
        ref_velocity = pin.getFrameVelocity(model, ref, frame, LWA).vector
        ref_acceleration = pin.getFrameClassicalAcceleration(model, ref, frame, LWA).vector
        error = np.zeros(6)
        error[:3] = ref.oMf[frame].translation + target_offset - data.oMf[frame].translation
        error[3:] = pin.log3(ref.oMf[frame].rotation @ data.oMf[frame].rotation.T)
        desired = ref_acceleration + _pd(kp, kd, error, ref_velocity - velocity)
        rows = slice(0, 6) if rotation else slice(0, 3)
        problem.task(J[rows], desired[rows] - drift[rows], weight, slice(0, model.nv))

    # -- solve -------------------------------------------------------------------------------
    def command(self, q: np.ndarray, v: np.ndarray, sample: Sample, contacts, searching: dict) -> Command:
        """Torques for the measured state (q, v) (Pinocchio layout) following `sample`, with the
        contacts `contacts` (ActiveContact) in use. `searching[frame]` is the offset (m, world) of a
        swing frame's target from the plan's (a frame moving on into its surface)."""
        model, data, gains, options = self.model, self.data, self.gains, self.options
        self._update(q, v, sample)
        nv = model.nv
        blocks = self._contact_blocks(contacts, v)
        sizes = [J.shape[1] for J, *_ in blocks]
        n = nv + sum(sizes)
        problem = _Problem(n, np.zeros((n, n)), np.zeros(n))
        self._momentum_task(problem, v)
        self._joint_tasks(problem, q, v, sample)
        active = {c.frame for c in contacts}
        for foot in FEET:
            if foot not in active:
                self._frame_task(problem, self.control.sole_frame[foot], searching.get(foot, np.zeros(3)), True,
                                 gains.swing_kp, gains.swing_kd, gains.w_swing)
        for hand in HANDS:
            if hand not in active:
                self._frame_task(problem, self.control.planned_frame[hand], searching.get(hand, np.zeros(3)), False,
                                 gains.hand_kp, gains.hand_kd, gains.w_hand)
        equality, inequality = [], []
        jacobian_t = np.zeros((nv, n - nv))
        start = nv
        for contact, (J_t, motion, rhs, wrench), size in zip(contacts, blocks, sizes):
            columns = slice(start, start + size)
            jacobian_t[:, start - nv:start - nv + size] = J_t
            problem.task(motion, rhs, gains.w_contact, slice(0, nv))
            planned = sample.forces.get(contact.frame, np.zeros(6))
            planned = np.concatenate([planned, np.zeros(6 - len(planned))])
            wrench_rows = wrench if contact.frame in FEET else wrench[:3]
            problem.task(wrench_rows, planned[:wrench_rows.shape[0]], gains.w_force, columns)
            problem.diagonal(np.zeros(size), gains.w_regularisation, columns)
            inequality.append(self._cone_rows(contact, size, n, start))
            start += size
        M, h = data.M, data.nle
        base = np.hstack([M[:6], -jacobian_t[:6]])
        equality.append((base, -h[:6]))
        torque = np.hstack([M[6:], -jacobian_t[6:]])
        limit = self.torque_limit
        inequality.append((torque, -limit - h[6:], limit - h[6:]))
        x, status, iterations = self._solve(problem, equality, inequality)
        tau = np.clip(torque @ x + h[6:], -limit, limit)
        forces = {}
        for contact, (_, _, _, wrench), size, offset in zip(contacts, blocks, sizes, np.cumsum([0] + sizes[:-1])):
            value = wrench @ x[nv + offset:nv + offset + size]
            forces[contact.frame] = value if contact.frame in FEET else value[:3]
        return Command(tau=tau, forces=forces, status=status, iterations=iterations)

    def _cone_rows(self, contact: ActiveContact, size: int, n: int, start: int):
        """Rows C x ≤ 0 of the inner friction pyramid and f_n ≥ 0 (≤ the contact's share of its
        load cap), for each 3-D point force (the block of a contact depends only on its normal, μ and
        point count: built once)."""
        key = (tuple(np.asarray(contact.normal, dtype=float)), contact.mu, size)
        rows = self._cones.get(key)
        if rows is None:
            basis = tangent_basis(contact.normal)
            mu = self.options.friction_fraction * contact.mu * np.cos(np.pi / FACETS)
            block = np.vstack([_DIRECTIONS @ basis[:, :2].T - mu * basis[:, 2], -basis[:, 2]])
            rows = self._cones[key] = np.kron(np.eye(size // 3), block)
        C = np.zeros((len(rows), n))
        C[:, start:start + size] = rows
        low = np.full(len(C), -INFINITY)
        high = np.zeros(len(C))
        if contact.load < 1.0:     # the f_n >= 0 rows (-f_n <= 0) also get -f_n >= -cap
            low[FACETS::FACETS + 1] = -contact.load * self.weight / (size // 3)
        elif contact.frame in HANDS and self.options.hand_press > 0.0:   # a loaded hand presses: f_n >= hand_press
            high[FACETS::FACETS + 1] = -self.options.hand_press
        return C, low, high

    def _solve(self, problem: _Problem, equality, inequality):
        A = np.vstack([rows for rows, _ in equality])
        b = np.concatenate([rhs for _, rhs in equality])
        C = np.vstack([rows for rows, _, _ in inequality])
        low = np.concatenate([lo for _, lo, _ in inequality])
        high = np.concatenate([hi for _, _, hi in inequality])
        key = (problem.n, A.shape[0], C.shape[0])
        qp = self._solvers.get(key)
        if qp is not None:
            qp.update(problem.H, problem.g, A, b, C, low, high)
            qp.solve()
        if qp is None or qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # a new problem size, or the warm start failed: solve from scratch, from the minimiser under
            # the equalities alone (started from zero instead, proxsuite reported G1's crossing primal
            # infeasible 26 times, where this start solves the same QPs in 7-21 iterations), then warm-start
            qp = self._solvers[key] = proxsuite.proxqp.dense.QP(*key)
            qp.settings.eps_abs = 1e-6
            qp.settings.verbose = False
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            qp.init(problem.H, problem.g, A, b, C, low, high)
            qp.solve()
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp.results.x.copy(), str(qp.results.info.status).rsplit(".", 1)[-1], int(qp.results.info.iter)
