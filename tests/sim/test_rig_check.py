"""Models know their rig: the camera check accepts the collection's camera, refuses a moved one."""

from __future__ import annotations

from pathlib import Path

from skilladapt.sim import rig_check
from skilladapt.sim.descriptions import load_scene
from skilladapt.sim.scene import SceneConfig

RIGS = Path(__file__).resolve().parents[2] / "examples" / "rigs"


def test_the_collection_camera_is_accepted_under_new_light_and_grasps_and_a_moved_one_refused() -> None:
    ref = rig_check.collection_reference("hammer", SceneConfig())
    same = rig_check.run("hammer", deploy_scene=SceneConfig(), reference=ref, trials=3, seed=7)
    moved = rig_check.run("hammer", deploy_scene=load_scene(RIGS / "camera_left.toml"), reference=ref, trials=3, seed=7)
    assert same["same_rig"] and not moved["same_rig"]
    assert same["accepted"] == 3, same["rows"]
    assert moved["refused"] == 3, moved["rows"]
