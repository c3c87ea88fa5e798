"""The simulated Sawyer as a :class:`skilladapt.protocols.Robot`, plus inverse kinematics.

IK choice. Two candidates were measured on this 2-core CPU machine:

* pytorch-kinematics 0.10: its MJCF loader fails on mujoco 4 (joint-type map keyed by enums),
  its URDF path works but is a *different* model (robosuite's ``sawyer_arm.urdf``; the grip site
  and gripper offsets would have to be re-derived and kept in step), and ``PseudoInverseIK``
  with 8 retries took 15-20 ms per solve.
* Damped least squares on MuJoCo's own Jacobian (``mj_jacSite`` on a scratch ``MjData`` of the
  very model that is simulated and rendered): ~0.15 ms per iteration from Python, ~5 iterations
  for a target within ±10 cm / ±20° of a warm start, so ~0.8 ms per solve (2 ms over the coarse
  ±30 cm / ±60° range, restarts included; ``python -m skilladapt.sim.bench`` prints the figures).
  It is exact for the simulated kinematics by construction.

We use the second: the same compiled model, no second kinematic description to keep in step, and
fast enough for ≥ 15 collected samples/s.

The solver: ``dq = Jᵀ(JJᵀ + λ²I)⁻¹ e + (I - J⁺J) dq₀`` with ``e`` the 6-D pose error (world frame),
``dq₀`` a null-space pull towards a rest posture and away from joint limits (the Sawyer has 7
joints, one redundant DoF), joint limits enforced by clipping, random restarts when a solve
stalls, and :class:`~skilladapt.errors.UnreachablePoseError` when none converges. The random
restart postures of a solve are drawn from a generator seeded by that solve's own inputs (the
target, the warm start, the solver's ``seed``; :func:`_restart_rng`): the same target from the same
state gives the same joints whatever was solved before (issue 15: a generator carried over between
trials made the earlier trials choose the IK branch).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError, UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.sim.grasp import GraspSlip
from skilladapt.sim.scene import RobotRealism, SimWorld
from skilladapt.types import F64


def _rotvec(R: F64) -> F64:
    """Rotation vector of one 3x3 rotation (fast scalar path; ``se3.so3_log`` is batched and ~100x
    slower per call). Robust near 0 and near pi via the quaternion."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > max(R[0, 0], R[1, 1], R[2, 2]):
        w = 0.5 * np.sqrt(max(1.0 + tr, 0.0))
        f = 0.25 / w
        x, y, z = (R[2, 1] - R[1, 2]) * f, (R[0, 2] - R[2, 0]) * f, (R[1, 0] - R[0, 1]) * f
    else:
        i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        qi = 0.5 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 0.0))
        f = 0.25 / qi
        q = [0.0, 0.0, 0.0]
        q[i] = qi
        q[j] = (R[j, i] + R[i, j]) * f
        q[k] = (R[k, i] + R[i, k]) * f
        w = (R[k, j] - R[j, k]) * f
        x, y, z = q
    v = np.array([x, y, z])
    if w < 0:
        w, v = -w, -v
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        return 2.0 * v
    return (2.0 * np.arctan2(n, w) / n) * v


@dataclass
class IKResult:
    q: F64
    success: bool
    pos_err_m: float
    rot_err_rad: float
    iterations: int
    restarts: int = 0


@dataclass
class IKSolver:
    """Damped-least-squares IK for the ``eef`` site on ``world.model`` (uses ``world.scratch``).

    ``pos_tol_m``/``rot_tol_rad``: convergence thresholds (defaults 10 µm / 2e-5 rad, well
    inside the 0.1 mm / 0.05° the tests ask for). ``limit_margin_rad``: how close to a joint limit
    the null-space term starts pushing back. ``q_rest``: posture preferred in the null space
    (default: :func:`reference_posture`, the posture at the reference pose farthest from the limits).
    """

    world: SimWorld
    pos_tol_m: float = 1e-5
    rot_tol_rad: float = 2e-5
    max_iters: int = 80
    restarts: int = 8
    damping: float = 2e-3
    max_step_rad: float = 0.4
    null_gain: float = 0.15
    limit_margin_rad: float = 0.3
    seed: int = 0
    q_rest: F64 | None = None

    def __post_init__(self) -> None:
        w = self.world
        self.lo = w.arm_limits[:, 0].copy()
        self.hi = w.arm_limits[:, 1].copy()
        self._jacp = np.zeros((3, w.model.nv))
        self._jacr = np.zeros((3, w.model.nv))
        self._d = w.scratch
        if self.q_rest is None:
            self.q_rest = np.clip(np.asarray(w.config.home_qpos, float), self.lo, self.hi)
            self.q_rest = reference_posture(w, self)

    def _fk(self, q: F64) -> F64:
        w, d = self.world, self._d
        d.qpos[w.arm_qpos_adr] = q
        mujoco.mj_kinematics(w.model, d)
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[w.eef_site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[w.eef_site]
        return T

    def fk(self, q: NDArray[np.float64]) -> F64:
        """``T_world_eef`` for arm joint positions ``q`` (other joints as in the live state)."""
        self._d.qpos[:] = self.world.data.qpos
        return self._fk(np.asarray(q, float))

    def _null_target(self, q: F64) -> F64:
        assert self.q_rest is not None
        pull = self.null_gain * (self.q_rest - q)
        m = self.limit_margin_rad
        # push away from limits: grows quadratically inside the margin
        near_lo = np.clip((self.lo + m - q) / m, 0.0, None)
        near_hi = np.clip((q - (self.hi - m)) / m, 0.0, None)
        return pull + 0.5 * m * (near_lo**2 - near_hi**2)

    def _solve_from(self, T: F64, q0: F64, max_iters: int) -> IKResult:
        w, d = self.world, self._d
        q = np.clip(q0.copy(), self.lo, self.hi)
        R_t, p_t = T[:3, :3], T[:3, 3]
        lam2 = self.damping**2
        eye6 = np.eye(6)
        dofs = w.arm_dof_adr
        pos_err = rot_err = np.inf
        for it in range(1, max_iters + 1):
            Tc = self._fk(q)
            e_p = p_t - Tc[:3, 3]
            e_r = _rotvec(R_t @ Tc[:3, :3].T)
            pos_err, rot_err = float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r))
            if pos_err < self.pos_tol_m and rot_err < self.rot_tol_rad:
                return IKResult(q, True, pos_err, rot_err, it)
            mujoco.mj_comPos(w.model, d)
            mujoco.mj_jacSite(w.model, d, self._jacp, self._jacr, w.eef_site)
            J = np.vstack([self._jacp[:, dofs], self._jacr[:, dofs]])
            e = np.concatenate([e_p, e_r])
            JJt = J @ J.T
            A = np.linalg.inv(JJt + lam2 * eye6)
            dq = J.T @ (A @ e)
            # null-space projection with the same damped inverse (exact enough away from singularities)
            z = self._null_target(q) * min(1.0, (pos_err + 0.1 * rot_err) / 0.01)
            dq += z - J.T @ (A @ (J @ z))
            n = np.abs(dq).max()
            if n > self.max_step_rad:
                dq *= self.max_step_rad / n
            q = np.clip(q + dq, self.lo, self.hi)
        return IKResult(q, False, pos_err, rot_err, max_iters)

    def solve(
        self,
        T_world_eef: NDArray[np.float64],
        q_init: NDArray[np.float64] | None = None,
        *,
        max_iters: int | None = None,
        restarts: int | None = None,
    ) -> IKResult:
        """Joint positions reaching ``T_world_eef``; ``success`` False when no restart converged
        (``q`` is then the best attempt). Does not raise; see :meth:`solve_or_raise`."""
        T = se3.check_rigid(T_world_eef, "T_world_eef")
        w = self.world
        self._d.qpos[:] = w.data.qpos
        q0 = w.arm_qpos if q_init is None else np.asarray(q_init, float)
        iters = self.max_iters if max_iters is None else int(max_iters)
        n_restarts = self.restarts if restarts is None else int(restarts)
        best = self._solve_from(T, q0, iters)
        total = best.iterations
        seeds = [self.q_rest] if n_restarts > 0 else []
        if n_restarts > 1:
            rng = _restart_rng(self.seed, "solve", T, q0)
            seeds += [rng.uniform(self.lo, self.hi) for _ in range(n_restarts - 1)]
        k = 0
        for s in seeds:
            if best.success:
                break
            k += 1
            r = self._solve_from(T, np.asarray(s, float), iters)
            total += r.iterations
            if r.success or (r.pos_err_m + 0.1 * r.rot_err_rad) < (best.pos_err_m + 0.1 * best.rot_err_rad):
                best = r
        best.iterations = total
        best.restarts = k if seeds else 0
        return best

    def solve_or_raise(self, T_world_eef: NDArray[np.float64], q_init: NDArray[np.float64] | None = None) -> F64:
        """Like :meth:`solve`, raising :class:`UnreachablePoseError` when the pose cannot be reached."""
        r = self.solve(T_world_eef, q_init)
        if not r.success:
            p = np.asarray(T_world_eef, float)[:3, 3]
            raise UnreachablePoseError(
                f"the Sawyer cannot reach T_world_eef at position {np.round(p, 4).tolist()} m: after "
                f"{r.restarts} restarts the closest IK solution is {r.pos_err_m * 1e3:.2f} mm / "
                f"{np.degrees(r.rot_err_rad):.2f}° away (tolerance {self.pos_tol_m * 1e3:.3f} mm / "
                f"{np.degrees(self.rot_tol_rad):.4f}°) within the joint limits; expected a pose inside the "
                "arm's workspace"
            )
        return r.q

    def solve_nearest(self, T_world_eef: NDArray[np.float64], q_from: NDArray[np.float64]) -> F64:
        """Joint positions for ``T_world_eef`` nearest ``q_from``: the local solution when it converges,
        otherwise the nearest (by the largest joint change) of the solutions seeded from the wrist flips
        of ``q_from``, the rest posture and random postures, i.e. the change of IK branch a move
        to it would make. Raises :class:`UnreachablePoseError` when none converges."""
        q_from = np.asarray(q_from, float)
        r = self.solve(T_world_eef, q_from, restarts=0)
        if r.success:
            return r.q
        seeds = []
        for d4, d6 in ((np.pi, np.pi), (np.pi, -np.pi), (-np.pi, np.pi), (-np.pi, -np.pi)):
            s = q_from.copy()
            s[4] += d4
            s[5] = -s[5]
            s[6] += d6
            seeds.append(s)
        seeds.append(np.asarray(self.q_rest, float))
        rng = _restart_rng(self.seed, "nearest", np.asarray(T_world_eef, float), q_from)
        seeds += [rng.uniform(self.lo, self.hi) for _ in range(max(0, self.restarts - 1))]
        best, best_jump = None, np.inf
        for s in seeds:
            r = self.solve(T_world_eef, np.clip(s, self.lo, self.hi), restarts=0)
            jump = float(np.abs(r.q - q_from).max())
            if r.success and jump < best_jump:
                best, best_jump = r.q, jump
        if best is None:
            return self.solve_or_raise(T_world_eef, q_from)  # raises unless its own restarts converge
        return best


#: a teleport's IK starts from the last teleport's command when the arm is within this of it (rad)
TELEPORT_WARM_START_TOL_RAD = 1e-3


def _restart_rng(seed: int, kind: str, T: F64, q0: F64) -> np.random.Generator:
    """The generator of one solve's random restart postures: a function of the solver's ``seed``,
    which search and the target's exact float64 bytes, so no state carries over from one solve to the
    next. Not of the warm start ``q0``: two arms asked for the same target from warm starts a
    rounding error (or an arrival error) apart must not restart from different postures, or the
    redundant arm's IK lands on different elbow postures (two paired collections did, at 1e-15 apart)."""
    del q0  # the restarts are where the arm might be, whatever it starts from
    h = hashlib.blake2b(digest_size=16)
    h.update(kind.encode())
    h.update(np.ascontiguousarray(T, dtype=np.float64).tobytes())
    words = np.frombuffer(h.digest(), dtype=np.uint32).tolist()
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, *words])


def reference_posture(world: SimWorld, ik: IKSolver | None = None) -> F64:
    """Arm joints at the reference EEF pose, choosing among the wrist branches (j6 and j6 ∓ 2π) the
    solution farthest from the joint limits. Cached on the world."""
    cached = getattr(world, "_reference_qpos", None)
    if cached is not None:
        return cached.copy()
    ik = ik or IKSolver(world, q_rest=np.clip(np.asarray(world.config.home_qpos, float), *world.arm_limits.T))
    lo, hi = world.arm_limits[:, 0], world.arm_limits[:, 1]
    home = np.clip(np.asarray(world.config.home_qpos, float), lo, hi)
    best, best_margin = None, -np.inf
    for shift in (0.0, -2 * np.pi, 2 * np.pi):
        seed = home.copy()
        seed[6] += shift
        if not lo[6] <= seed[6] <= hi[6]:
            continue
        r = ik.solve(world.T_world_ref, seed, restarts=0, max_iters=200)
        if not r.success:
            continue
        for k in (6,):  # the last joint spans > 2π: try its other branch too
            for alt in (r.q[k] - 2 * np.pi, r.q[k] + 2 * np.pi, r.q[k]):
                q = r.q.copy()
                q[k] = alt
                if np.all(q >= lo) and np.all(q <= hi):
                    margin = float(np.minimum(q - lo, hi - q).min())
                    if margin > best_margin:
                        best, best_margin = q, margin
    if best is None:
        raise UnreachablePoseError("the reference EEF pose (SceneConfig.reference_eef_pose) is not reachable")
    world._reference_qpos = best  # type: ignore[attr-defined]
    return best.copy()


@dataclass
class MoveResult:
    """What the last :meth:`SimRobot.move_eef_to` did."""

    reached: bool
    pos_err_m: float
    rot_err_rad: float
    duration_s: float
    cartesian: bool  # False when it fell back to joint-space interpolation
    reconfigured: bool = False  # True when that change of IK branch took longer than max_duration_s


class SimRobot:
    """The simulated arm, implementing :class:`skilladapt.protocols.Robot`.

    ``move_eef_to`` interpolates the pose (translation linear, rotation geodesic) at
    ``max_linear_speed``/``max_angular_speed``, solves IK every control cycle (warm-started) and
    steps the physics; then holds until the pose is within ``settle_pos_m``/``settle_rot_rad`` (or
    ``settle_time_s`` passes, e.g. when a contact blocks it; :attr:`last_move` records which).
    ``servo_eef`` runs one control cycle towards a streamed target. ``teleport_eef_to`` is the
    fast kinematic mode for self-supervised data collection (IK, set joints, no dynamics).

    ``velocity_feedforward`` (default on): for the control cycle after each command the position servo
    is given ``q + (kv/kp) q̇_d`` (``q̇_d`` the commanded joint velocity), which turns its
    ``kp (q_cmd - q) - kv q̇`` into a PD on the tracking error: a streamed path is tracked without the
    velocity lag (~4 mm at 5 cm/s before, < 1 mm now). When no new command comes the servo holds ``q``.

    **An uncalibrated arm** (``realism``, default ``world.config.robot``, a
    :class:`~skilladapt.sim.scene.RobotRealism`; ``RobotRealism.off()`` for a perfect arm). The
    controller works in its own joint coordinates, the *encoder* readings ``q_enc = q + δ + n``:

    * ``δ``, the joint zero offsets (calibration error), drawn once per arm from
      ``realism.calibration_seed``: std 0.06° per joint. A Sawyer-class arm without a kinematic
      calibration is ~1 mm off in absolute position: over 40 calibration seeds these offsets put the
      true EEF 1.0 mm (RMS) from where the controller believes it at the reference pose; seed 0 (the
      default arm) 0.84 mm / 0.066°. The error is consistent (the same posture, the same error) but
      not a fixed EEF offset: it changes with the posture, so two IK postures of one pose (the
      redundant 7th joint) differ by ~0.06 mm, and poses across the workspace by more.
    * ``n``, encoder noise, fresh at every reading: std 0.002° per joint (a few counts of a
      high-resolution absolute encoder), 0.04 mm RMS at the EEF.

    :meth:`eef_pose` (what the method sees, the protocol's "measured" pose) is the forward
    kinematics of the nominal model at ``q_enc``; commands are solved by IK on the same nominal model
    and executed as ``q_enc - δ``, so commanding ``T`` puts the true EEF slightly off ``T``, the same
    way every time, while the arm reports ``T``. :meth:`true_eef_pose` is the truth (the simulator's
    scoring and the oracle use it; the method never does).

    * Repeatability: every arrival (the end of a teleport or a move) lands off its command by a
      random joint error, std 0.0022° per joint: ISO 9283 repeatability (mean + 3 std of the distance
      to the mean arrival) 0.09 mm at the EEF alone, the Sawyer's published ±0.1 mm; 0.14 mm with
      the posture-dependent calibration error of the default arm. The encoders see it (it is a real
      displacement), so the reported pose follows it.
    * Slip: the grasped object shifts in the fingers under load (:class:`~skilladapt.sim.grasp.GraspSlip`,
      checked after every control cycle).
    * Robot time: a teleport advances :meth:`now` (and so the frames' timestamps) by the time the
      same joint motion takes at the arm's planned joint speed and acceleration limits plus a settle
      time (:func:`joint_move_time`; Rethink's ``sawyer_moveit_config`` limits, 0.75-1.0 rad/s and
      2 rad/s², and 0.3 s settle). That is the robot time reported for a collection; moves and servo
      cycles take their simulated time as before.

    The random draws (noise, repeatability, slip) come from three generators seeded by ``noise_seed``
    (default ``world.config.seed``); two robots with different seeds (the empty-gripper and the
    object collections) draw different errors; :meth:`reseed` restarts them (one trial, one seed).
    """

    def __init__(
        self,
        world: SimWorld,
        *,
        control_dt: float | None = None,
        max_linear_speed: float = 0.25,
        max_angular_speed: float = 1.2,
        max_joint_speed: float = 2.0,
        settle_pos_m: float = 2e-4,
        settle_rot_rad: float = np.radians(0.05),
        settle_time_s: float = 1.0,
        ik: IKSolver | None = None,
        velocity_feedforward: bool = True,
        realism: RobotRealism | None = None,
        noise_seed: int | Sequence[int] | None = None,
    ) -> None:
        self.world = world
        dt = world.config.control_dt if control_dt is None else float(control_dt)
        n = round(dt / world.model.opt.timestep)
        if n < 1 or abs(n * world.model.opt.timestep - dt) > 1e-9:
            raise InvalidInputError(
                f"control_dt {dt} s must be a positive multiple of the physics timestep {world.model.opt.timestep} s"
            )
        self._substeps = n
        self._dt = n * world.model.opt.timestep
        self.max_linear_speed = float(max_linear_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.max_joint_speed = float(max_joint_speed)
        self.settle_pos_m = float(settle_pos_m)
        self.settle_rot_rad = float(settle_rot_rad)
        self.settle_time_s = float(settle_time_s)
        self.ik = ik or IKSolver(world)
        self.last_move: MoveResult | None = None
        self.velocity_feedforward = bool(velocity_feedforward)
        m = world.model
        # position servo: tau = kp (ctrl - q) - kv qdot; commanding ctrl = q_d + (kv / kp) qdot_d during the
        # cycle turns it into a PD on the tracking error (no velocity lag)
        kp = m.actuator_gainprm[world.arm_actuators, 0]
        kv = -m.actuator_biasprm[world.arm_actuators, 2]
        self._lead_s = np.where(kp > 0, kv / np.maximum(kp, 1e-12), 0.0)
        self._q_ref: F64 | None = None
        self.realism = _check_realism(world.config.robot if realism is None else realism, len(world.arm_qpos_adr))
        #: the joint zero offsets δ (rad) of this arm's encoders: q_enc = q_true + δ (+ noise)
        self.joint_offset_rad = joint_offsets(self.realism, len(world.arm_qpos_adr))
        self._slip: GraspSlip | None = None
        self._teleport_q: F64 | None = None  # the last teleport's commanded joints (controller coordinates)
        self.reseed(world.config.seed if noise_seed is None else noise_seed)

    def reseed(self, seed: int | Sequence[int]) -> None:
        """Restart the generators of the encoder noise, the arrival errors and the slips from ``seed``:
        one stream each, so that reading the encoders once more (a guard's tracking check, a log)
        never changes where the arm arrives or how the object slips."""
        words = [int(seed)] if isinstance(seed, int | np.integer) else [int(x) for x in seed]
        root = np.random.SeedSequence([0x5A7E, *(w % (1 << 64) for w in words)])
        enc, arrival, slip = (np.random.default_rng(s) for s in root.spawn(3))
        self._rng, self._arrival_rng = enc, arrival
        self._slip = GraspSlip(self.world, self.realism, slip) if self.realism.slip else None

    # ---- Robot protocol ------------------------------------------------------------------------

    @property
    def control_dt(self) -> float:
        return self._dt

    def now(self) -> float:
        return float(self.world.data.time)

    def eef_pose(self) -> F64:
        """The measured ``T_world_eef``: the nominal forward kinematics at the encoder reading (the
        controller's belief; see the class docstring). The truth is :meth:`true_eef_pose`."""
        return self.ik.fk(self.joint_positions)

    def true_eef_pose(self) -> F64:
        """The true ``T_world_eef`` (simulator ground truth: scoring and the oracle only)."""
        return self.world.eef_pose()

    def move_eef_to(self, T_world_eef: NDArray[np.float64], *, max_duration_s: float | None = None) -> None:
        T_goal = se3.check_rigid(T_world_eef, "T_world_eef")
        budget = np.inf if max_duration_s is None else float(max_duration_s)
        if budget <= 0:
            raise InvalidInputError(f"max_duration_s must be positive; got {max_duration_s}")
        q_cmd = self.commanded_q
        q_goal = self.ik.solve_nearest(T_goal, q_cmd)
        T_start = self.eef_pose()
        dist = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        ang = float(se3.geodesic_angle(se3.inverse(T_start) @ T_goal))
        dur = min(max(dist / self.max_linear_speed, ang / self.max_angular_speed, 2 * self._dt), budget)
        t0 = self.now()
        n = max(1, int(np.ceil(dur / self._dt)))
        q = q_cmd
        cartesian = True
        for i in range(1, n + 1):
            r = self.ik.solve(se3.interpolate(T_start, T_goal, i / n), q, max_iters=30, restarts=0)
            if not r.success or np.abs(r.q - q).max() > 4 * self.max_joint_speed * self._dt + 0.05:
                cartesian = False  # singular, a joint limit, or a branch flip on the way
                break
            q = r.q
            self._command(q)
        reconfigured = False
        if cartesian:
            q_goal = q  # the Cartesian path's own solution at the goal: no jump at the end
        else:
            # finish in joint space at the joint speed limit. When the goal lies on another IK branch this
            # takes longer than the budget: a real controller completes a reconfiguration rather than
            # stop the arm between two branches (which leaves the EEF anywhere; measured: 0.3 m / 139°
            # off when a servo step turned the peg past +48° about E y within 0.25 s)
            jump = float(np.abs(q_goal - q).max())
            m = max(1, int(np.ceil(jump / (self.max_joint_speed * self._dt))))
            reconfigured = self.now() - t0 + m * self._dt > budget
            for k in range(1, m + 1):
                self._command(q + (q_goal - q) * (k / m))
        # the arrival: the servo settles where the arm's repeatability lets it
        self._command(q_goal + self._arrival_error())
        # settle on the goal
        deadline = min(budget, dur + self.settle_time_s)
        if reconfigured:
            deadline = self.now() - t0 + min(self.settle_time_s, 0.3)
        reached = False
        while True:
            pe, re = self._pose_error(T_goal)
            if pe < self.settle_pos_m and re < self.settle_rot_rad:
                reached = True
                break
            if self.now() - t0 >= deadline:
                break
            self._step()
        pe, re = self._pose_error(T_goal)
        self.last_move = MoveResult(reached, pe, re, self.now() - t0, cartesian, reconfigured)

    def servo_eef(self, T_world_eef_target: NDArray[np.float64]) -> None:
        T = se3.check_rigid(T_world_eef_target, "T_world_eef_target")
        q_cmd = self.commanded_q
        r = self.ik.solve(T, q_cmd, max_iters=40, restarts=0)
        if not r.success:
            r = self.ik.solve(T, q_cmd)
            if not r.success:
                self.ik.solve_or_raise(T, q_cmd)
        dq = np.clip(r.q - q_cmd, -self.max_joint_speed * self._dt, self.max_joint_speed * self._dt)
        self._command(q_cmd + dq)

    # ---- extras --------------------------------------------------------------------------------

    def teleport_eef_to(self, T_world_eef: NDArray[np.float64], *, ik_from: NDArray[np.float64] | None = None) -> F64:
        """Kinematic move (no dynamics): IK on the nominal model, set the joints (plus the arrival
        error), ``mj_forward``. With ``realism.robot_time`` the robot's clock advances by the time
        the move would take (:func:`joint_move_time`), else no time passes.

        ``ik_from``: the joints (controller coordinates) the IK starts from, instead of the arm's
        current ones: the posture then depends on the target alone, not on the path
        (:func:`reference_posture_move`). Returns the commanded joint positions (the controller's
        coordinates). Raises :class:`UnreachablePoseError`."""
        T = se3.check_rigid(T_world_eef, "T_world_eef")
        q_from = self.world.arm_qpos + self.joint_offset_rad
        if ik_from is not None:
            q = self.ik.solve_or_raise(T, np.asarray(ik_from, float))
            return self._teleport_to(q, q_from)
        last = self._teleport_q
        if last is not None and float(np.max(np.abs(last - q_from))) < TELEPORT_WARM_START_TOL_RAD:
            # the controller starts IK from its own last command while the arm is still there (the
            # arrival error is ~1e-4 rad): the joint sequence then depends on the targets alone, as when
            # a real arm replays one, so two collections of one displacement sequence pair up posture
            # for posture (a warm start off by the arrival error can take the redundant arm's IK
            # to another elbow posture)
            q_from = last
        return self._teleport_to(self.ik.solve_or_raise(T, q_from), q_from)

    def _teleport_to(self, q: F64, q_from: F64) -> F64:
        self.world.set_arm_qpos(q - self.joint_offset_rad + self._arrival_error())
        self._teleport_q = q
        if self.realism.robot_time:
            r = self.realism
            self.world.data.time += joint_move_time(q - q_from, r.joint_speed_rad_s, r.joint_accel_rad_s2, r.settle_s)
        return q

    def place_joints(self, q: NDArray[np.float64]) -> None:
        """Kinematically place the arm at the controller joint positions ``q`` (what its IK returns;
        the servo holds ``q - δ``): no arrival error, no time. For the simulator's set-ups (a planned
        start posture), not a motion of the arm."""
        self.world.set_arm_qpos(np.asarray(q, float) - self.joint_offset_rad)

    def hold(self, duration_s: float) -> None:
        """Keep the current commands for ``duration_s`` of simulated time."""
        for _ in range(max(0, round(duration_s / self._dt))):
            self._step()

    @property
    def joint_positions(self) -> F64:
        """The encoder reading ``q_enc = q_true + δ + noise`` (rad): what the controller measures."""
        q = self.world.arm_qpos + self.joint_offset_rad
        if self.realism.encoder_noise:
            q = q + self._rng.normal(0.0, np.radians(self.realism.encoder_noise_std_deg), q.shape)
        return q

    def _arrival_error(self) -> F64:
        n = len(self.world.arm_qpos_adr)
        if not self.realism.repeatability:
            return np.zeros(n)
        return self._arrival_rng.normal(0.0, np.radians(self.realism.repeatability_std_deg), n)

    def _pose_error(self, T_goal: F64) -> tuple[float, float]:
        T = self.eef_pose()
        return float(np.linalg.norm(T[:3, 3] - T_goal[:3, 3])), float(se3.geodesic_angle(T[:3, :3].T @ T_goal[:3, :3]))

    def _commanded_true(self) -> F64:
        w = self.world
        ctrl = w.data.ctrl[w.arm_actuators]
        if self._q_ref is None or not np.array_equal(ctrl, self._q_ref):
            return ctrl.copy()  # someone else set the controls (reset, set_arm_qpos): start from them
        return self._q_ref.copy()

    @property
    def commanded_q(self) -> F64:
        """The joint positions last commanded (without the velocity feed-forward), in the
        controller's joint coordinates (the servo's true targets plus the offsets δ), a copy."""
        return self._commanded_true() + self.joint_offset_rad

    def _command(self, q: F64) -> None:
        """Command controller joint positions ``q`` for one cycle (the servo gets ``q - δ``)."""
        w = self.world
        q = np.asarray(q, float) - self.joint_offset_rad
        prev = self._commanded_true()
        if self.velocity_feedforward:
            w.data.ctrl[w.arm_actuators] = q + self._lead_s * (q - prev) / self._dt
            self._step()
        else:
            w.data.ctrl[w.arm_actuators] = q
            self._step()
        # the feed-forward lasts one cycle: holding (no new command) holds q itself
        w.data.ctrl[w.arm_actuators] = q
        self._q_ref = w.data.ctrl[w.arm_actuators].copy()

    def _step(self) -> None:
        self.world.step(self._substeps)
        if self._slip is not None:
            self._slip.update()


def joint_offsets(realism: RobotRealism, n_joints: int = 7) -> F64:
    """The arm's joint zero offsets δ (rad): ``N(0, joint_offset_std_deg)`` per joint from
    ``realism.calibration_seed`` (zeros without ``realism.calibration``)."""
    if not realism.calibration:
        return np.zeros(n_joints)
    rng = np.random.default_rng([0xCA1B, int(realism.calibration_seed) & 0xFFFFFFFF])
    return rng.normal(0.0, np.radians(realism.joint_offset_std_deg), n_joints)


def joint_move_time(
    dq: NDArray[np.float64], speed_rad_s: Sequence[float], accel_rad_s2: Sequence[float], settle_s: float = 0.0
) -> float:
    """Seconds a synchronised joint move by ``dq`` (rad) takes: each joint's trapezoidal (or
    triangular, when it never reaches full speed) profile at its speed and acceleration limit, the
    slowest joint deciding, plus ``settle_s``."""
    d = np.abs(np.asarray(dq, float))
    v, a = np.asarray(speed_rad_s, float), np.asarray(accel_rad_s2, float)
    full = d >= v * v / a
    t = np.where(full, d / v + v / a, 2.0 * np.sqrt(d / a))
    return float(t.max(initial=0.0)) + float(settle_s)


def _check_realism(r: RobotRealism, n_joints: int) -> RobotRealism:
    if not isinstance(r, RobotRealism):
        raise InvalidInputError(f"realism must be a skilladapt.sim.scene.RobotRealism; got {type(r).__name__}")
    stds = {
        "joint_offset_std_deg": r.joint_offset_std_deg,
        "encoder_noise_std_deg": r.encoder_noise_std_deg,
        "repeatability_std_deg": r.repeatability_std_deg,
        "slip_along_handle_std_m": r.slip_along_handle_std_m,
        "slip_across_std_m": r.slip_across_std_m,
        "slip_rotation_std_deg": r.slip_rotation_std_deg,
        "settle_s": r.settle_s,
    }
    bad = {k: v for k, v in stds.items() if not (np.isfinite(v) and v >= 0)}
    if bad:
        raise InvalidInputError(f"RobotRealism: {bad} must be finite and >= 0")
    if not (np.isfinite(r.slip_force_n) and r.slip_force_n > 0):
        raise InvalidInputError(f"RobotRealism.slip_force_n must be a positive force (N); got {r.slip_force_n}")
    for name in ("joint_speed_rad_s", "joint_accel_rad_s2"):
        v = np.asarray(getattr(r, name), float)
        if v.shape != (n_joints,) or not (np.isfinite(v).all() and (v > 0).all()):
            raise InvalidInputError(f"RobotRealism.{name} must be {n_joints} positive limits; got {getattr(r, name)}")
    return r


def time_ik(world: SimWorld, n: int = 50, seed: int = 0) -> dict[str, float]:
    """Mean IK solve time (ms) and iterations for random targets around the reference pose."""
    rng = np.random.default_rng(seed)
    ik = IKSolver(world, seed=seed)
    T_ref = world.T_world_ref
    q_ref = ik.solve_or_raise(T_ref)
    times, iters, ok = [], [], 0
    for _ in range(n):
        T = T_ref @ se3.random_uniform_box(rng, 0.1, np.radians(20))
        t = time.perf_counter()
        r = ik.solve(T, q_ref)
        times.append(time.perf_counter() - t)
        iters.append(r.iterations)
        ok += r.success
    return {"ik_ms": 1e3 * float(np.mean(times)), "ik_iters": float(np.mean(iters)), "ik_success": ok / n}


def reference_posture_move(robot: SimRobot, T_world_ref: NDArray[np.float64]) -> Callable[[NDArray[np.float64]], None]:
    """The kinematic move of the simulated collections: every target's IK starts from the posture
    the arm takes at ``T_world_ref`` (solved from the arm's posture as built), so a sample's posture
    depends on its target alone, not on the moves before it.

    Paired collections rely on it: the EEF-only and the object collection reach a sample in the
    same posture, and so does a collection resumed from its journal (with the arm's own IK warm
    start, a resumed session's postures differed from the uninterrupted one's by ~3 rad)."""
    q_ref = robot.ik.solve_or_raise(
        se3.check_rigid(T_world_ref, "T_world_ref"), robot.world.arm_qpos + robot.joint_offset_rad
    )

    def move(T_world_eef: NDArray[np.float64]) -> None:  # returns nothing: joints are not in the protocol
        robot.teleport_eef_to(T_world_eef, ik_from=q_ref)

    return move
