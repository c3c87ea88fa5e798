"""The uncalibrated arm (issue 14 item 3): calibration error and encoder noise in the pose the method
sees, repeatability of arrivals, slip of the object under load, robot time of a collection; and the
glass's symmetry as a user's (slightly wrong) declaration."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.sim import SimCamera, SimRobot, build_world
from skilladapt.sim.grasp import GraspSlip, get_grasp
from skilladapt.sim.robot import joint_offsets
from skilladapt.sim.scene import RobotRealism, SceneConfig


def _pos_mm(T):
    return 1e3 * np.asarray(T)[:3, 3]


def test_calibration_error_about_a_millimetre_and_consistent(fresh_box_world):
    """The arm reports the command; the true EEF is off by the calibration error, the same each visit."""
    world = fresh_box_world
    robot = SimRobot(world)
    T_ref = world.T_world_ref
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(3):
        robot.teleport_eef_to(T_ref @ se3.random_uniform_box(rng, 0.05, np.radians(20)))
        robot.teleport_eef_to(T_ref)
        believed, true = robot.eef_pose(), robot.true_eef_pose()
        assert np.linalg.norm(_pos_mm(believed) - _pos_mm(T_ref)) < 0.3  # encoder noise + arrival error
        errs.append(_pos_mm(true) - _pos_mm(believed))
    errs = np.array(errs)
    size = np.linalg.norm(errs, axis=1)
    assert 0.3 < size.mean() < 2.0, size  # seed 0: 0.84 mm (~1 mm: an uncalibrated Sawyer-class arm)
    assert np.abs(errs - errs.mean(0)).max() < 0.1  # consistent: the same error on every visit
    # elsewhere in the workspace the error differs (a joint offset is not a fixed EEF offset)
    robot.teleport_eef_to(T_ref @ se3.from_xyz_rotvec([0.0, 0.0, 0.0, 0.0, np.radians(40), 0.0]))
    other = _pos_mm(robot.true_eef_pose()) - _pos_mm(robot.eef_pose())
    assert np.linalg.norm(other - errs.mean(0)) > 0.1


def test_the_offsets_are_the_arms_identity():
    r = RobotRealism()
    np.testing.assert_array_equal(joint_offsets(r), joint_offsets(RobotRealism()))
    assert not np.array_equal(joint_offsets(r), joint_offsets(replace(r, calibration_seed=1)))
    assert np.abs(np.degrees(joint_offsets(r))).max() < 5 * r.joint_offset_std_deg
    np.testing.assert_array_equal(joint_offsets(replace(r, calibration=False)), np.zeros(7))


def test_a_perfect_arm_reports_the_truth(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world, realism=RobotRealism.off())
    robot.teleport_eef_to(world.T_world_ref @ se3.from_xyz_rotvec([0.02, 0.01, -0.03, 0.1, 0.2, 0.0]))
    np.testing.assert_array_equal(robot.eef_pose(), robot.true_eef_pose())
    np.testing.assert_array_equal(robot.eef_pose(), robot.eef_pose())


def test_encoder_noise_is_fresh_at_every_reading(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world, realism=replace(RobotRealism(), repeatability=False))
    robot.teleport_eef_to(world.T_world_ref)
    P = np.stack([_pos_mm(robot.eef_pose()) for _ in range(300)])
    spread = np.sqrt(((P - P.mean(0)) ** 2).sum(1).mean())
    assert 0.01 < spread < 0.1, spread  # mm RMS at the EEF (0.002° per joint)
    quiet = SimRobot(world, realism=replace(RobotRealism(), encoder_noise=False))
    np.testing.assert_array_equal(quiet.eef_pose(), quiet.eef_pose())


def _iso_repeatability_mm(robot, world, n=60):
    rng = np.random.default_rng(1)
    T_ref = world.T_world_ref
    arrivals = []
    for _ in range(n):
        robot.teleport_eef_to(T_ref @ se3.random_uniform_box(rng, 0.05, np.radians(15)))
        robot.teleport_eef_to(T_ref)
        arrivals.append(_pos_mm(robot.true_eef_pose()))
    A = np.stack(arrivals)
    d = np.linalg.norm(A - A.mean(0), axis=1)
    return float(d.mean() + 3 * d.std())  # ISO 9283 RP


def test_repeatability_of_arrivals(fresh_box_world):
    world = fresh_box_world
    rp = _iso_repeatability_mm(SimRobot(world), world)
    assert 0.05 < rp < 0.2, rp  # the Sawyer's published ±0.1 mm
    # measured: 0.14 mm (0.09 mm of it the arrivals, the rest the calibration error, which differs between
    # the IK's null-space postures of one pose). Without either only the IK tolerance (10 µm) is left: 0.006 mm
    exact = _iso_repeatability_mm(SimRobot(world, realism=replace(RobotRealism.off(), encoder_noise=True)), world, 10)
    assert exact < 0.02, exact


def test_move_eef_to_arrives_within_the_repeatability(fresh_box_world):
    world = fresh_box_world
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)
    T = world.T_world_ref @ se3.from_xyz_rotvec([0.03, -0.02, 0.02, 0.1, -0.1, 0.2])
    robot.move_eef_to(T)
    assert robot.last_move is not None and robot.last_move.reached
    assert np.linalg.norm(_pos_mm(robot.eef_pose()) - _pos_mm(T)) < 0.3


def test_two_collections_of_one_sequence_differ_slightly_and_still_pair(tools):
    """Paired collections: the same displacement sequence, two robots (the empty gripper, the object),
    two independent error streams: not bit-identical, yet within the pairing tolerance."""
    from skilladapt.learning.collect import DEFAULT_RANGES, sample_displacement
    from skilladapt.learning.segment.train import PAIR_ATOL_M, paired_indices

    measured = {}
    for name, obj, seed in (("eef", None, 11), ("object", tools.BoxTool(), 12)):
        with build_world(obj=obj) as world:
            robot = SimRobot(world, noise_seed=seed)
            R = world.T_world_ref
            N, T = [], []
            for i in range(12):
                robot.teleport_eef_to(R @ sample_displacement(0, i, DEFAULT_RANGES, None, 0.0))
                T.append(robot.eef_pose())
                N.append(se3.project_to_se3(se3.inverse(R) @ T[-1]))
            measured[name] = _Samples(index=np.arange(12), N=np.stack(N), T_world_eef=np.stack(T))
    a, b = measured["object"], measured["eef"]
    d_mm = 1e3 * np.linalg.norm(a.T_world_eef[:, :3, 3] - b.T_world_eef[:, :3, 3], axis=1)
    assert d_mm.min() > 1e-3 and d_mm.max() < 1e3 * PAIR_ATOL_M, d_mm  # differ by ~0.1 mm, not bit-identical
    np.testing.assert_array_equal(paired_indices(a, b), np.arange(12))


class _Samples(SimpleNamespace):
    """The fields of skilladapt.learning.dataset.Samples that paired_indices reads."""

    def __len__(self) -> int:
        return len(self.index)


def _press_on_the_table(world, realism, seed):
    """Lower the held box tool's head 1.5 cm into the table and lift it again; returns the grasp after."""
    world.reset()
    world.set_grasp(se3.identity())
    robot = SimRobot(world, realism=realism, noise_seed=seed)
    robot.teleport_eef_to(world.T_world_ref)
    down = world.T_world_ref.copy()
    down[2, 3] = world.config.table_height + 0.015  # the head's lower face 1.5 cm below the table top
    robot.move_eef_to(down, max_duration_s=2.0)
    robot.hold(0.3)
    robot.move_eef_to(world.T_world_ref, max_duration_s=1.5)
    return get_grasp(world), robot


def test_the_object_slips_in_the_fingers_under_load(fresh_box_world):
    world = fresh_box_world
    G1, robot = _press_on_the_table(world, RobotRealism(), seed=3)
    assert robot._slip is not None and robot._slip.slips >= 1
    slip_mm = 1e3 * np.abs(G1[:3, 3])
    assert 0.0 < slip_mm.max() < 2.0, slip_mm  # sub-millimetre per event
    assert 0.0 < np.degrees(se3.geodesic_angle(G1)) < 1.0
    G2, _ = _press_on_the_table(world, RobotRealism(), seed=3)
    np.testing.assert_array_equal(G1, G2)  # deterministic per seed
    G3, _ = _press_on_the_table(world, RobotRealism(), seed=4)
    assert not np.array_equal(G1, G3)
    G0, _ = _press_on_the_table(world, replace(RobotRealism(), slip=False), seed=3)
    np.testing.assert_array_equal(G0, se3.identity())  # the weld holds without slip
    world.set_grasp(se3.identity())


def test_slips_run_mostly_along_the_handle(box_world):
    g = GraspSlip(box_world, RobotRealism(), np.random.default_rng(0))
    d = np.stack([g.draw() for _ in range(2000)])
    std_mm = 1e3 * d[:, :3, 3].std(0)
    assert std_mm[0] > 4 * max(std_mm[1], std_mm[2]), std_mm  # along O x: 0.3 mm; across: 0.05 mm
    assert np.degrees(se3.geodesic_angle(d)).mean() < 0.5


def test_collection_reports_the_robot_time_of_its_moves(tmp_path, fresh_box_world):
    from skilladapt.learning.collect import collect
    from skilladapt.sim.proxies import protocol_rig

    world = fresh_box_world
    sim = SimRobot(world)
    robot, camera = protocol_rig(sim, SimCamera(world, "rgb", resolution=(32, 32)))
    moves = []

    def move(T):
        t0 = robot.now()
        robot.teleport_eef_to(T)
        moves.append(robot.now() - t0)

    t0 = robot.now()
    collect(
        robot,
        camera,
        tmp_path / "ds",
        n_samples=4,
        kind="eef",
        R_world_eef=world.T_world_ref,
        move=move,
        progress=False,
    )
    m = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert m["extra"]["robot_time_s"] == pytest.approx(robot.now() - t0)
    assert m["extra"]["robot_time_s"] == pytest.approx(sum(moves))
    assert len(moves) >= 6 and min(moves) >= sim.realism.settle_s  # reference, 4 samples, return
    # re-opening the finished dataset adds no robot time
    collect(
        robot,
        camera,
        tmp_path / "ds",
        n_samples=4,
        kind="eef",
        R_world_eef=world.T_world_ref,
        move=move,
        progress=False,
    )
    again = json.loads((tmp_path / "ds" / "manifest.json").read_text())["extra"]["robot_time_s"]
    assert again == m["extra"]["robot_time_s"]
    # without robot time the teleports take none
    flat, cam = protocol_rig(SimRobot(world, realism=replace(RobotRealism(), robot_time=False)), camera)
    collect(
        flat,
        cam,
        tmp_path / "flat",
        n_samples=2,
        kind="eef",
        R_world_eef=world.T_world_ref,
        move=flat.teleport_eef_to,
        progress=False,
    )
    assert json.loads((tmp_path / "flat" / "manifest.json").read_text())["extra"]["robot_time_s"] == 0.0


@pytest.mark.parametrize(
    "bad",
    [
        {"joint_offset_std_deg": -0.1},
        {"encoder_noise_std_deg": float("nan")},
        {"slip_force_n": 0.0},
        {"joint_speed_rad_s": (1.0, 1.0)},
        {"joint_accel_rad_s2": (2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 0.0)},
    ],
)
def test_bad_realism_levels_are_typed_errors(box_world, bad):
    with pytest.raises(InvalidInputError, match="RobotRealism"):
        SimRobot(box_world, realism=replace(RobotRealism(), **bad))


def test_the_realism_is_on_by_default_and_one_switch_turns_it_off():
    r = SceneConfig().robot
    assert r.calibration and r.encoder_noise and r.repeatability and r.slip and r.robot_time
    off = RobotRealism.off()
    assert not (off.calibration or off.encoder_noise or off.repeatability or off.slip or off.robot_time)


# ---- the symmetry as a user's declaration ------------------------------------------------------


def _glass_pairs(n=200, seed=0):
    """Skill / deployment grasps of the glass: small displacements around the reference grasp, each
    at any rotation about the stem (the unobservable one)."""
    from skilladapt.sim.learning import reference_grasp
    from skilladapt.sim.objects import get_object

    axis = np.asarray(get_object("glass").symmetry_axis, float)
    R = reference_grasp("glass")
    rng = np.random.default_rng(seed)

    def grasp():
        roll = se3.make(se3.so3_exp(axis * rng.uniform(-np.pi, np.pi)), np.zeros(3))
        return R @ se3.random_uniform_box(rng, 0.02, np.radians(10)) @ roll

    S = np.stack([grasp() for _ in range(n)])
    D = np.stack([grasp() for _ in range(n)])
    return R, axis, S, D


def _symmetric_error_with_declared_axis(axis_error_deg):
    """The method's best case: each alignment is exactly its training label, canonical under the
    declared symmetry; scored with the true symmetry (skilladapt.geometry.metrics.symmetric_pose_errors)."""
    from skilladapt.geometry.metrics import symmetric_pose_errors
    from skilladapt.sim.learning import object_symmetry

    R, axis, S, D = _glass_pairs()
    sym = object_symmetry("glass", axis_error_deg=axis_error_deg)
    X_S, X_D = sym.canonical(R @ se3.inverse(S)), sym.canonical(R @ se3.inverse(D))
    e = symmetric_pose_errors(se3.inverse(X_S) @ X_D, S @ se3.inverse(D), D, axis)
    return float(e.translation_mm.mean()), float(e.angle_deg.mean())


def test_the_declared_glass_axis_is_a_few_degrees_off_the_truth():
    from skilladapt.sim.learning import DECLARED_AXIS_ERROR_DEG, object_symmetry, true_object_symmetry

    truth, declared = true_object_symmetry("glass"), object_symmetry("glass")
    assert truth is not None and declared is not None
    tilt = np.degrees(np.arccos(np.clip(np.dot(truth.axis_eef, declared.axis_eef), -1, 1)))
    assert tilt == pytest.approx(DECLARED_AXIS_ERROR_DEG, abs=1e-9) and DECLARED_AXIS_ERROR_DEG == 3.0
    assert declared.point_eef_m == truth.point_eef_m
    assert object_symmetry("glass", axis_error_deg=0.0) == truth
    assert object_symmetry("hammer") is None
    with pytest.raises(InvalidInputError):
        object_symmetry("glass", axis_error_deg=-1.0)


def test_the_symmetric_error_grows_with_the_declared_axis_error():
    """Measured (200 synthetic pairs, rolls uniform about the stem): 0° -> 0 mm / 0°,
    3° -> 0.96 mm / 3.7°, 10° -> 3.2 mm / 12.4° (mean): about 1.24° of error per degree of tilt."""
    e0, e3, e10 = (_symmetric_error_with_declared_axis(a) for a in (0.0, 3.0, 10.0))
    assert e0[0] < 1e-6 and e0[1] < 1e-6  # the true axis: the canonical labels lose nothing
    assert 0.5 < e3[1] < 6.0 and 0.2 < e3[0] < 2.0, e3
    assert 2.5 < e10[1] / e3[1] < 4.0 and 2.5 < e10[0] / e3[0] < 4.0, (e3, e10)  # about linear in the tilt


def test_paired_collections_visit_the_same_joint_sequence_despite_their_own_errors():
    """The empty-gripper and the object collection replay one displacement sequence on arms that draw
    different encoder / arrival errors: their IK must still pick the same posture for every sample
    (the redundant arm once landed on another elbow posture, from warm starts 1e-15 apart)."""
    from skilladapt.learning.collect import DEFAULT_RANGES, sample_displacement
    from skilladapt.sim.learning import reference_grasp
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import SceneConfig, build_world

    with (
        build_world(SceneConfig()) as w1,
        build_world(SceneConfig(), obj=get_object("hammer"), T_eef_obj=reference_grasp("hammer")) as w2,
    ):
        r1, r2 = SimRobot(w1, noise_seed=1), SimRobot(w2, noise_seed=2)
        R = w1.T_world_ref
        r1.teleport_eef_to(R)
        r2.teleport_eef_to(R)
        worst = 0.0
        for i in range(80):
            N = sample_displacement(0, i, DEFAULT_RANGES, DEFAULT_RANGES.scaled(0.25), 0.35)
            worst = max(worst, float(np.abs(r1.teleport_eef_to(R @ N) - r2.teleport_eef_to(R @ N)).max()))
        assert worst < 1e-9, worst


def _postures(root, stop_after=None, *, n=40):
    """Collect ``n`` EEF-only samples into ``root`` with the simulated collection's move, stopped by an
    interrupt after ``stop_after`` moves and resumed from the journal; the joints after every move."""
    from skilladapt.learning.collect import collect
    from skilladapt.sim.camera import SimCamera
    from skilladapt.sim.robot import SimRobot, reference_posture_move
    from skilladapt.sim.scene import SceneConfig, build_world

    q: dict[bytes, np.ndarray] = {}
    for limit in (stop_after, None) if stop_after is not None else (None,):
        with build_world(SceneConfig()) as world:
            robot = SimRobot(world, noise_seed=1)
            sim_move = reference_posture_move(robot, world.T_world_ref)
            calls = [0]

            def move(T, world=world, sim_move=sim_move, calls=calls, limit=limit):
                calls[0] += 1
                if limit is not None and calls[0] > limit:
                    raise KeyboardInterrupt
                sim_move(T)
                q[np.round(T, 9).tobytes()] = np.array(world.arm_qpos, float)

            camera = SimCamera(world, "rgb", seed=2)
            try:
                collect(
                    robot,
                    camera,
                    root,
                    n_samples=n,
                    kind="eef",
                    object_name="eef",
                    R_world_eef=world.T_world_ref,
                    move=move,
                    progress=False,
                    chunk_size=8,
                )
            except KeyboardInterrupt:
                assert limit is not None
    return q


def test_a_resumed_collection_reaches_every_sample_in_the_same_posture(tmp_path):
    """A collection stopped part-way and resumed from its journal puts the arm in the posture the
    uninterrupted one had at every sample: the paired EEF-only collection was made straight through,
    and a pair of frames only pairs if the arm stands alike in both (with IK warm-started from the
    previous move, the resumed postures differed by ~3 rad and the object segmenter learned the arm)."""
    straight = _postures(tmp_path / "a")
    resumed = _postures(tmp_path / "b", stop_after=21)
    common = set(straight) & set(resumed)
    assert len(common) >= 40
    worst = max(float(np.abs(straight[k] - resumed[k]).max()) for k in common)
    assert worst < 0.01, worst  # the arrival errors differ (another session's stream), the posture does not
