"""A Gymnasium environment per simulated task, for policies that act in EEF space (LeRobot's and others').

:class:`TaskEnv` runs one of the tasks of :mod:`skilladapt.sim.tasks` on the simulated Sawyer, with the
tool already in the gripper. Every episode draws a fixture pose (``task.sample_fixture_pose``) and
starts the arm with the tool at the first pose of the task's scripted tool path (above the fixture,
where the approach begins); the policy then commands the EEF. A deployment under an estimated (or no)
correction ``C`` starts instead at the skill's first EEF pose rewritten by that ``C`` (``start_correction``
at :meth:`TaskEnv.reset`, ``start="taught"``; :class:`skilladapt.sim.policy_deploy.AlignedEpisodes`
does it per episode), as a deployer sets the arm where the ``C`` it believes in says the skill starts.

The arm's start posture is planned (:func:`~skilladapt.sim.tasks.replay.plan_start_posture`) so that the
EEF can follow the whole task under the episode's grasp, as an operator sets an arm up for a task
(a redundant arm's posture decides whether a tilted wrist reaches the end of the path); the
policy sees none of it.

Frames. Poses are given in the **task frame** ``T_world_task`` (:func:`task_frame`): the EEF's pose
at the demonstration's bottleneck under the skill grasp, at the nominal fixture. A fixed frame, so an
absolute EEF target ``T`` adapts as ``T · C`` in it exactly as in the robot's base frame
(``T_task_eef · C = T_world_task⁻¹ · (T_world_eef · C)``), and the rotation vectors of every pose a
task visits stay far from the ±π cut of the rotation-vector chart (the gripper points down in the
world frame: ``[π, 0, 0]``, where the chart jumps).

Spaces (``float32``):

* ``observation["agent_pos"]`` ``(7,)``: the measured EEF pose ``T_task_eef`` as
  ``[x, y, z, wx, wy, wz]`` (metres, rotation vector) and the gripper's opening (metres between the
  finger joints; the tool is held throughout, the gripper is not commanded);
* ``observation["environment_state"]`` ``(3,)``: what the policy may know of the fixture, its pose
  relative to the nominal one ``[dx, dy, dyaw]`` (metres, radians, world frame) — what a fixture
  detector or DOME's wrist-camera servo gives; nothing of the grasp;
* ``observation["pixels"]["external"]`` ``(H, W, 3) uint8`` when ``image_size`` is given: the
  scene's external camera with its sensor noise;
* ``action`` ``(6,)``: the EEF target ``T_task_eef`` as ``[x, y, z, wx, wy, wz]``. One action per
  ``1/fps`` s; the arm tracks the straight line (geodesic in rotation) from the previous target to it
  over the control cycles in between (easing in from rest on the first step), every cycle through
  the sim's :class:`~skilladapt.safety.CommandGuard` (a command it refuses ends the episode as a
  failure, ``info["rejected"]``).

The episode lasts the demonstration plus :attr:`TaskEnv.hold_s` (truncated there); the task's own
success test (:meth:`Task.evaluate` through its :class:`~skilladapt.sim.tasks.base.Monitor`) is
``info["is_success"]`` on the last step, as LeRobot's evaluation reads it.

The grasp (``grasp=``, or ``options={"grasp": ...}`` at :meth:`reset`): ``"skill"`` (the task's skill
grasp, under which demonstrations are recorded), ``"sampled"`` (a new grasp drawn like
``skilladapt task-eval`` draws them: up to ``grasp_slide_m`` along the handle and ``grasp_rot_deg``
about the closing axis, only grasps with which the task is physically possible) or a given
``T_eef_obj`` (4x4). :meth:`oracle_correction` is the true ``C = S · D⁻¹`` (simulator ground truth: the
oracle and scoring only; a policy or an adapter never gets it).

:func:`expert_actions` is the scripted demonstrator: the task's tool path under the skill grasp,
sampled at the environment's rate, as actions.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.sim.skills_scripted import ScriptedDemo, record_demo
from skilladapt.sim.tasks import get_task
from skilladapt.sim.tasks.base import Task
from skilladapt.types import F64

#: the instruction of each tool's task (LeRobot's ``task``; :func:`instruction`)
INSTRUCTIONS = {
    "peg": "insert the peg into the hole",
    "hammer": "hammer the nail into the board",
    "screwdriver": "put the screwdriver into the screw's slot",
    "bread": "put the bread into the toaster slot",
    "spoon": "stir the mug with the spoon",
    "wrench": "put the wrench's head onto the nut",
    "glass": "put the glass upright onto the rack",
}
#: the reset option LeRobot's evaluation loop passes (``lerobot.envs.utils.NEW_ROLLOUT_OPTION``); ignored
LEROBOT_ROLLOUT_OPTION = "lerobot_new_rollout"
#: the policy's rate (actions per second) unless told otherwise
DEFAULT_FPS = 10
#: the camera's key in ``observation["pixels"]`` (and ``observation.images.<key>`` in a dataset)
CAMERA_KEY = "external"
GRASP_CHOICES = ("skill", "sampled")
#: where an episode starts by default (``start=``): the skill's start rewritten by the exact C, or as taught
START_CHOICES = ("adapted", "taught")
#: the Gymnasium namespace of the tasks (``gym.make("skilladapt/peg_4mm")``; :func:`register_envs`)
GYM_NAMESPACE = "skilladapt"


def instruction(task: Task) -> str:
    """The task's instruction: its own description when it has one, else its tool's."""
    text = task.description or INSTRUCTIONS.get(task.object_name, "")
    return text.strip() or f"do the {task.name} task"


def task_frame(task: Task) -> F64:
    """``T_world_task``: the EEF pose at the bottleneck of ``task``'s demonstration under its skill grasp,
    at the nominal fixture pose (see the module docstring)."""
    poses = record_demo(task, task.nominal_T_world_fixture).trajectory.world_poses()
    return np.asarray(poses[task.bottleneck_index], float)


def pose_to_vec(T: ArrayLike) -> np.ndarray:
    """``[x, y, z, wx, wy, wz]`` of a pose (``float32``)."""
    return se3.to_xyz_rotvec(T).astype(np.float32)


def vec_to_pose(v: ArrayLike) -> F64:
    """The pose of ``[x, y, z, wx, wy, wz]``; a typed error for anything but 6 finite numbers."""
    a = np.asarray(v, dtype=float)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise InvalidInputError(f"an EEF action is 6 finite numbers [x, y, z, wx, wy, wz]; got {np.asarray(v)!r}")
    return se3.from_xyz_rotvec(a)


def fixture_offset(task: Task, T_world_fixture: F64) -> np.ndarray:
    """``[dx, dy, dyaw]`` of a fixture pose from the task's nominal one (``float32``)."""
    T0 = task.nominal_T_world_fixture
    d = T_world_fixture[:3, 3] - T0[:3, 3]
    R = T0[:3, :3].T @ T_world_fixture[:3, :3]
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return np.array([d[0], d[1], yaw], dtype=np.float32)


class TaskEnv(gym.Env):
    """One simulated task as a Gymnasium environment (see the module docstring).

    ``scene``: a :class:`~skilladapt.sim.scene.SceneConfig` (default: the honest rig at the task's
    control rate); ``seed``: the arm's noise streams and the default fixture draws. ``start_jitter``
    ``(metres, degrees)``: each episode's start EEF pose is moved off the path's first pose by up to this
    much per axis (uniform; recordings use it so a policy learns to join the path from nearby starts).
    ``start``: where an episode starts unless :meth:`reset` is given a ``start_correction``:
    ``"adapted"`` (the skill's start rewritten by the exact ``C``: the tool at its path's start) or
    ``"taught"`` (the skill's EEF start pose unchanged: an unadapted deployment).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": DEFAULT_FPS}  # noqa: RUF012 (gymnasium's API)

    def __init__(
        self,
        task: str = "peg_4mm",
        *,
        grasp: str | ArrayLike = "skill",
        fps: int = DEFAULT_FPS,
        image_size: tuple[int, int] | None = None,
        grasp_slide_m: float = 0.10,
        grasp_rot_deg: float = 90.0,
        hold_s: float = 1.0,
        start_jitter: tuple[float, float] = (0.0, 0.0),
        start: str = "adapted",
        scene: Any = None,
        render_mode: str | None = "rgb_array",
        seed: int = 0,
    ) -> None:
        from skilladapt.sim.robot import SimRobot
        from skilladapt.sim.scene import SceneConfig, build_world

        self.task = get_task(task)
        self._check_grasp(grasp)
        if start not in START_CHOICES:
            raise InvalidInputError(f"start must be one of {START_CHOICES}; got {start!r}")
        self.start = start
        self.default_grasp = grasp
        steps = round(1.0 / (fps * self.task.dt)) if fps > 0 else 0
        if steps < 1 or abs(steps * self.task.dt * fps - 1.0) > 1e-6:
            raise InvalidInputError(
                f"fps must divide the task's control rate {1 / self.task.dt:.0f} Hz into whole cycles; got {fps}"
            )
        self.fps = int(fps)
        self.cycles_per_step = steps
        self.hold_s = float(hold_s)
        jitter = np.asarray(start_jitter, float)
        if jitter.shape != (2,) or not np.all(np.isfinite(jitter)) or np.any(jitter < 0):
            raise InvalidInputError(f"start_jitter is (metres, degrees) >= 0; got {start_jitter!r}")
        self.start_jitter_m, self.start_jitter_rad = float(jitter[0]), float(np.radians(jitter[1]))
        self.grasp_slide_m, self.grasp_rot_deg = float(grasp_slide_m), float(grasp_rot_deg)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.fps}
        cfg = scene if scene is not None else SceneConfig(control_dt=self.task.dt)
        self.world = build_world(
            cfg,
            self.task.obj,
            self.task,
            task_layout=self.task.nominal_T_world_fixture,
            T_eef_obj=self.task.skill_grasp,
        )
        self.robot = SimRobot(self.world, noise_seed=[0x6E7, int(seed)])
        self.T_world_task = task_frame(self.task)
        #: the instruction (what LeRobot's evaluation loop reads as the observation's ``task``)
        self.task_description = instruction(self.task)
        # the tool path is fixed in the fixture frame: every episode has the same length
        n_demo = len(self.task.tool_path(self.task.nominal_T_world_fixture))
        self.max_steps = int(np.ceil((n_demo - 1) / self.cycles_per_step + self.hold_s * self.fps))
        self._T_task_world = se3.inverse(self.T_world_task)
        self.image_size = None if image_size is None else (int(image_size[0]), int(image_size[1]))
        self.camera = None
        if self.image_size is not None:
            from skilladapt.sim.camera import SimCamera, stream_seed

            self.camera = SimCamera(
                self.world, "rgb", resolution=self.image_size, seed=stream_seed("policy-env", task, seed)
            )
        f32 = np.float32
        spaces: dict[str, gym.Space] = {
            "agent_pos": gym.spaces.Box(-np.inf, np.inf, (7,), f32),
            "environment_state": gym.spaces.Box(-np.inf, np.inf, (3,), f32),
        }
        if self.image_size is not None:
            H, W = self.image_size
            spaces["pixels"] = gym.spaces.Dict({CAMERA_KEY: gym.spaces.Box(0, 255, (H, W, 3), np.uint8)})
        self.observation_space = gym.spaces.Dict(spaces)
        # a target within 1 m of the task frame's origin (the guard's workspace is tighter), any rotation vector
        bound = np.array([1.0, 1.0, 1.0, np.pi, np.pi, np.pi], f32)
        self.action_space = gym.spaces.Box(-bound, bound, (6,), f32)
        self._rng = np.random.default_rng(seed)
        self.demo: ScriptedDemo | None = None
        self.T_world_fixture: F64 = self.task.nominal_T_world_fixture
        self.grasp: F64 = np.asarray(self.task.skill_grasp, float)
        self._steps = 0
        self._guard: Any = None
        self._monitor: Any = None
        self._target: F64 = np.eye(4)
        self._done = True

    # ---- set-up ----------------------------------------------------------------------------------

    @staticmethod
    def _check_grasp(grasp: Any) -> None:
        if isinstance(grasp, str):
            if grasp not in GRASP_CHOICES:
                raise InvalidInputError(f"grasp must be one of {GRASP_CHOICES} or a 4x4 T_eef_obj; got {grasp!r}")
        else:
            se3.check_rigid(grasp, "grasp (T_eef_obj)")

    def _draw_grasp(self, grasp: Any, demo: ScriptedDemo) -> F64:
        S = np.asarray(self.task.skill_grasp, float)
        if isinstance(grasp, str) and grasp == "skill":
            return S
        if not isinstance(grasp, str):
            return se3.check_rigid(grasp, "grasp (T_eef_obj)")
        from skilladapt.sim.grasp import GraspSampler
        from skilladapt.sim.tasks.replay import hand_clearance

        sampler = GraspSampler(
            self.world,
            S,
            seed=int(self._rng.integers(2**31)),
            max_slide_m=self.grasp_slide_m,
            max_rot_deg=self.grasp_rot_deg,
        )
        D = sampler.sample()
        for _ in range(50):  # a grasp with which the task is physically possible (as task-eval draws them)
            self.world.set_grasp(D)
            if hand_clearance(self.world, self.task, demo.eef_poses(corrective_from_grasps(S, D))) >= 0.0:
                break
            D = sampler.sample()
        return D

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """A new episode: a fixture pose, a grasp (``options["grasp"]``, default the env's ``grasp``), the
        tool at the start of the task's path. ``options["T_world_fixture"]`` fixes the fixture pose.

        ``options["start_correction"]`` (a 4x4 ``C``): start where a deployer who believes in this ``C``
        puts the arm, the skill's first EEF pose rewritten as ``T · C`` (and the posture set up for the
        skill's EEF path rewritten so). Default: the exact ``C``, the tool at the path's start. With an
        estimated ``C`` the tool starts off the path by its error, as on a real rig; with the identity
        the arm starts where the skill was taught to start (no adaptation)."""
        from skilladapt.sim.tasks.replay import plan_start_posture, sim_guard

        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self.robot.reseed([0x6E7, int(seed)])
        options = dict(options or {})
        options.pop(LEROBOT_ROLLOUT_OPTION, None)
        grasp = options.pop("grasp", self.default_grasp)
        self._check_grasp(grasp)
        T_fix = options.pop("T_world_fixture", None)
        C_start = options.pop("start_correction", None)
        if C_start is not None:
            C_start = se3.check_rigid(C_start, "start_correction (C)")
        elif self.start == "taught":
            C_start = np.eye(4)
        if options:
            raise InvalidInputError(
                f"unknown reset options {sorted(options)}; known: grasp, T_world_fixture, start_correction"
            )
        w, task = self.world, self.task
        self.T_world_fixture = (
            task.sample_fixture_pose(self._rng) if T_fix is None else se3.check_rigid(T_fix, "T_world_fixture")
        )
        w.reset()
        task.place_fixture(w.model, w.data, self.T_world_fixture)
        self.demo = record_demo(task, self.T_world_fixture)
        self.grasp = self._draw_grasp(grasp, self.demo)
        w.reset()
        task.place_fixture(w.model, w.data, self.T_world_fixture)
        w.set_grasp(self.grasp)
        # the EEF path the arm is set up for: the skill's EEF path (the tool's path under the skill grasp)
        # rewritten by the correction the deployer believes in, C_start (default the exact C: the EEF path
        # that moves the tool along the task's path under the episode's grasp). The episode starts at its
        # first pose.
        tool_path = task.tool_path(self.T_world_fixture)
        if C_start is None:
            path = tool_path @ se3.inverse(self.grasp)
        else:
            path = tool_path @ se3.inverse(np.asarray(task.skill_grasp, float)) @ C_start
        T_start = path[0]
        if self.start_jitter_m > 0 or self.start_jitter_rad > 0:  # a start a little off the path's first pose
            r = self._rng
            xi = np.concatenate(
                [r.uniform(-1, 1, 3) * self.start_jitter_m, r.uniform(-1, 1, 3) * self.start_jitter_rad]
            )
            T_start = T_start @ se3.make(se3.so3_exp(xi[3:]), xi[:3])
        # the arm's posture: one from which the EEF can follow the whole task with this grasp (the tool
        # along its path), as an operator would set the arm up; the policy is not told the path
        q0, _ = plan_start_posture(self.robot, np.concatenate([T_start[None], path[1:]]))
        getattr(self.robot, "place_joints", w.set_arm_qpos)(q0)
        self._guard = sim_guard(self.robot)
        self._guard.start(self.robot.eef_pose())
        self._target = self.robot.eef_pose()
        self._monitor = task.monitor(w.model)
        self._steps = 0
        self._done = False
        return self._observation(), self._info()

    # ---- stepping --------------------------------------------------------------------------------

    def step(self, action: ArrayLike) -> tuple[dict, float, bool, bool, dict]:
        if self._done:
            raise InvalidInputError("the episode is over: call reset() first")
        T_goal = self.T_world_task @ vec_to_pose(np.asarray(action, float).reshape(-1))
        start = self._target
        n = self.cycles_per_step
        tau = np.arange(1, n + 1) / n
        # the arm starts at rest: the first step eases in (s = τ²(2 − τ): zero speed at the start, the
        # straight line's speed at its end), so the first command is a small step from where the arm is
        s = tau * tau * (2.0 - tau) if self._steps == 0 else tau
        path = se3.interpolate(start, T_goal, s)
        info: dict[str, Any] = {}
        terminated = False
        try:
            for T in path:
                cmd = np.asarray(self._guard.filter(T).T_out)
                self.robot.servo_eef(cmd)
                self._monitor.update(self.world.data)
        except UnsafeCommandError as exc:
            terminated = True
            info["rejected"] = str(exc)[:200]
        self._target = T_goal
        self._steps += 1
        truncated = self._steps >= self.max_steps
        success = False
        if terminated or truncated:
            self._done = True
            if not terminated:
                result = self._monitor.result(self.world.data)
                success = bool(result.success)
                info["task_info"] = {k: float(v) for k, v in result.info.items() if isinstance(v, int | float)}
        info.update(self._info())
        info["is_success"] = success
        return self._observation(), float(success), terminated, truncated, info

    # ---- what the policy sees --------------------------------------------------------------------

    def _observation(self) -> dict[str, Any]:
        w = self.world
        T_task_eef = self._T_task_world @ self.robot.eef_pose()
        opening = float(np.sum(w.data.qpos[w.finger_qpos_adr]))
        obs: dict[str, Any] = {
            "agent_pos": np.concatenate([pose_to_vec(T_task_eef), [opening]]).astype(np.float32),
            "environment_state": fixture_offset(self.task, self.T_world_fixture),
        }
        if self.camera is not None:
            obs["pixels"] = {CAMERA_KEY: self.camera.render_rgb_sensor()}
        return obs

    def _info(self) -> dict[str, Any]:
        C = self.oracle_correction()
        return {
            "step": self._steps,
            "grasp_change_mm": float(1e3 * np.linalg.norm(C[:3, 3])),
            "grasp_change_deg": float(np.degrees(se3.geodesic_angle(C))),
        }

    @property
    def _max_episode_steps(self) -> int:  # what LeRobot's rollout reads (gymnasium's TimeLimit name)
        return self.max_steps

    def oracle_correction(self) -> F64:
        """The true ``C = S · D⁻¹`` of this episode (simulator ground truth: oracle and scoring only)."""
        return corrective_from_grasps(np.asarray(self.task.skill_grasp, float), self.grasp)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self.camera is not None:
            return self.camera.render_rgb()
        from skilladapt.sim.camera import SimCamera

        self.camera = SimCamera(self.world, "rgb", resolution=(240, 320))
        return self.camera.render_rgb()

    def close(self) -> None:
        self.world.close()


def register_envs() -> None:
    """Register every task with Gymnasium as ``skilladapt/<task>`` (idempotent); ``gym.make`` passes its
    keyword arguments to :class:`TaskEnv`."""
    from skilladapt.sim.tasks import TASKS

    for name in TASKS:
        env_id = f"{GYM_NAMESPACE}/{name}"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{__name__}:TaskEnv", kwargs={"task": name}, disable_env_checker=True)


def expert_actions(env: TaskEnv) -> np.ndarray:
    """The scripted demonstrator's actions for the current episode ``(max_steps, 6)`` ``float32``: the
    task's EEF path under the skill grasp at the environment's rate (one pose every ``1/fps`` s), then
    the last pose held. Needs a reset episode under the skill grasp (the demonstration's grasp)."""
    if env.demo is None:
        raise InvalidInputError("reset the environment before asking for the expert's actions")
    poses = env.demo.eef_poses()
    idx = np.minimum(np.arange(1, env.max_steps + 1) * env.cycles_per_step, len(poses) - 1)
    T_task = se3.inverse(env.T_world_task) @ poses[idx]
    return np.stack([pose_to_vec(T) for T in T_task])


__all__ = [
    "CAMERA_KEY",
    "DEFAULT_FPS",
    "GRASP_CHOICES",
    "GYM_NAMESPACE",
    "INSTRUCTIONS",
    "START_CHOICES",
    "TaskEnv",
    "expert_actions",
    "fixture_offset",
    "instruction",
    "pose_to_vec",
    "register_envs",
    "task_frame",
    "vec_to_pose",
]
