"""Ground-truth walls (issue 14 item 4): the learned path sees the Robot / Camera protocols only."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.errors import InvalidInputError
from skilladapt.geometry import se3
from skilladapt.protocols import Camera, Robot
from skilladapt.sim import SimCamera, SimRobot
from skilladapt.sim.proxies import CAMERA_MEMBERS, ROBOT_MEMBERS, ProtocolCamera, ProtocolRobot, protocol_rig
from skilladapt.sim.scene import RobotRealism

GROUND_TRUTH = (
    "world",
    "true_eef_pose",
    "ik",
    "joint_positions",
    "commanded_q",
    "realism",
    "joint_offset_rad",
    "render_segmentation",
    "render_depth_true",
    "render_rgb",
    "rng",
    "model",
    "data",
)


def _public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


def test_the_proxies_expose_only_the_protocols(box_world):
    robot, camera = protocol_rig(SimRobot(box_world), SimCamera(box_world, "rgbd", resolution=(32, 32)))
    assert isinstance(robot, Robot) and isinstance(camera, Camera)
    assert _public(robot) == set(ROBOT_MEMBERS)
    assert _public(camera) == set(CAMERA_MEMBERS)
    for name in GROUND_TRUTH:
        assert not hasattr(robot, name), name
        assert not hasattr(camera, name), name
    with pytest.raises(AttributeError):
        robot.world = box_world  # slots: nothing can be hung on them either
    assert not hasattr(type(robot), "__getattr__") and not hasattr(type(camera), "__getattr__")
    assert not hasattr(robot, "__dict__") and not hasattr(camera, "__dict__")


def test_the_proxies_forward_the_protocol(box_world):
    sim = SimRobot(box_world, realism=RobotRealism.off())
    cam = SimCamera(box_world, "rgbd", resolution=(32, 32))
    robot, camera = ProtocolRobot(sim), ProtocolCamera(cam)
    assert robot.control_dt == sim.control_dt and robot.now() == sim.now()
    np.testing.assert_array_equal(robot.eef_pose(), sim.eef_pose())
    T = box_world.T_world_ref @ se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.0, 0.05])
    assert robot.teleport_eef_to(T) is None  # no joint positions through the wall
    np.testing.assert_allclose(sim.eef_pose(), T, atol=2e-5)
    robot.teleport_eef_to(box_world.T_world_ref)
    f = camera.capture()
    assert camera.resolution == (32, 32) and f.rgb is not None and f.depth is not None
    # wrapping twice is one wall; wrapping something that is not a robot / camera is a typed error
    assert _public(ProtocolRobot(robot)) == set(ROBOT_MEMBERS)
    with pytest.raises(InvalidInputError, match="Robot"):
        ProtocolRobot(cam)
    with pytest.raises(InvalidInputError, match="Camera"):
        ProtocolCamera(sim)


class _Spy:
    """Records the types of the robot and camera the pipeline's steps receive."""

    def __init__(self, monkeypatch, module, names):
        self.seen: list[tuple[str, type, type]] = []
        for name in names:
            original = getattr(module, name)

            def wrapped(*args, _name=name, _original=original, **kwargs):
                robot = next((a for a in args if hasattr(a, "eef_pose")), None)
                camera = next((a for a in args if hasattr(a, "capture")), None)
                self.seen.append((_name, type(robot), type(camera)))
                return _original(*args, **kwargs)

            monkeypatch.setattr(module, name, wrapped)


@pytest.mark.slow
def test_the_tiny_pipeline_runs_end_to_end_through_the_walls(tmp_path, monkeypatch):
    """Collection (both), calibration and a deployment alignment through GraspAdapter, with nothing
    but the protocols: every step receives a ProtocolRobot / ProtocolCamera."""
    import torch

    from skilladapt.adaptation.adapter import GraspAdapter
    from skilladapt.learning import pipeline
    from skilladapt.sim.learning import ensure_models, reference_grasp
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.scene import SceneConfig, build_world

    torch.set_num_threads(1)
    spy = _Spy(monkeypatch, pipeline, ("collect_eef", "collect_object", "calibrate_confidence"))
    model_dir = ensure_models("hammer", "rgb", preset="tiny", root=tmp_path, progress=False)
    steps = {name for name, _, _ in spy.seen}
    assert steps == {"collect_eef", "collect_object", "calibrate_confidence"}, spy.seen
    for name, r, c in spy.seen:
        assert r is ProtocolRobot and c is ProtocolCamera, (name, r, c)
    aligner = pipeline.load_aligner(model_dir, object_name="hammer", modality="rgb")
    R = reference_grasp("hammer")
    S = R @ se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.1, 0.0])
    D = R @ se3.from_xyz_rotvec([-0.01, 0.0, 0.0, 0.0, -0.1, 0.0])
    with build_world(SceneConfig(), obj=get_object("hammer"), T_eef_obj=R) as world:
        robot, camera = protocol_rig(SimRobot(world), SimCamera(world, "rgb"))
        adapter = GraspAdapter({"hammer": aligner}, min_confidence=0.0)  # the walls are tested, not a tiny model
        world.set_grasp(S)
        adapter.record_skill_grasp("hammer_nail", "hammer", robot, camera)
        world.set_grasp(D)
        adapter.deploy("hammer", robot, camera)
        C = adapter.correction("hammer_nail").C_eef
    assert np.isfinite(C).all()
    t = __import__("json").loads((model_dir / "timings.json").read_text())
    # the collections' robot time is reported beside their compute time, and not added to it
    assert t["collect_eef_robot_s"] > 0 and t["collect_object_robot_s"] > 0
    compute = sum(v for k, v in t.items() if k.endswith("_s") and k != "total_s" and not k.endswith("_robot_s"))
    assert t["total_s"] == pytest.approx(compute)
