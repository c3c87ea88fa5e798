"""Do models refuse a rig they were not trained for? The camera check, scored on deployments.

Every model bundle carries the camera's view at collection (``camera_reference``, written by
:func:`skilladapt.learning.pipeline.train_alignment` from the dataset's reference frame), and
:class:`skilladapt.GraspAdapter` checks the live camera against it before every alignment. This
benchmark deploys ``--trials`` times under a scene (``--scene``, default the collection's own) with
a deployment grasp, the deployment lighting and a fresh camera noise stream each, the robot at the
reference pose as the adapter puts it, and counts how often the check accepts::

    python -m skilladapt.sim.rig_check --object hammer                      # the right camera
    python -m skilladapt.sim.rig_check --object hammer --scene examples/rigs/camera_left.toml

Without ``--model-dir`` the reference view is made exactly as the pipeline makes it (the
collection scene's reference frame under the collection's camera stream), so no training is
needed; with it, the trained models' own stored view is used. Results go to
``out/rig_check/<object>-<scene>.json`` (``--publish DIR`` also writes ``DIR/rig_check.json``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from skilladapt.adaptation.camera_check import CameraReference
from skilladapt.errors import SkillAdaptError
from skilladapt.io import atomic_write_json
from skilladapt.sim import splits
from skilladapt.sim.camera import SimCamera, stream_seed
from skilladapt.sim.descriptions import load_scene, resolve_object
from skilladapt.sim.experiments.accuracy import sample_near_reference as _sample_grasp
from skilladapt.sim.learning import reference_grasp, scene_fingerprint
from skilladapt.sim.objects import get_object
from skilladapt.sim.robot import SimRobot
from skilladapt.sim.scene import SceneConfig, build_world, deployment_scene


def collection_reference(object_name: str, scene: SceneConfig) -> CameraReference:
    """The reference view the pipeline stores: the collection's first frame, at the reference pose."""
    with build_world(scene, obj=get_object(object_name), T_eef_obj=reference_grasp(object_name)) as world:
        SimRobot(world).teleport_eef_to(world.T_world_ref)
        camera = SimCamera(world, "rgb", seed=stream_seed("rig check reference", object_name, scene.seed))
        return CameraReference.capture(camera)


def run(
    object_name: str,
    *,
    deploy_scene: SceneConfig,
    collect_scene: SceneConfig | None = None,
    reference: CameraReference | None = None,
    trials: int = 20,
    seed: int = splits.SPAN,
) -> dict[str, Any]:
    """Deploy ``trials`` times under ``deploy_scene``; the share the camera check accepts."""
    collect_scene = collect_scene or SceneConfig()
    ref = reference or collection_reference(object_name, collect_scene)
    R_grasp = reference_grasp(object_name)
    rows = []
    t0 = time.perf_counter()
    for k in range(trials):
        trial_seed = seed + k
        with build_world(
            deployment_scene(deploy_scene, trial_seed), obj=get_object(object_name), T_eef_obj=R_grasp
        ) as world:
            world.set_grasp(_sample_grasp(world, R_grasp, trial_seed))
            SimRobot(world).teleport_eef_to(world.T_world_ref)
            camera = SimCamera(world, "rgb", seed=stream_seed("rig check", object_name, trial_seed))
            check = ref.measure(camera.capture())
        rows.append(
            {
                "trial_seed": trial_seed,
                "accepted": not check.moved,
                "shift_px": check.shift_px,
                "rotation_deg": check.rotation_deg,
                "scale": check.scale,
                "inlier_fraction": check.inlier_fraction,
                "matched": check.matched,
            }
        )
    accepted = sum(r["accepted"] for r in rows)
    return {
        "object": object_name,
        "collect_scene": scene_fingerprint(collect_scene),
        "deploy_scene": scene_fingerprint(deploy_scene),
        "same_rig": scene_fingerprint(collect_scene) == scene_fingerprint(deploy_scene),
        "trials": trials,
        "accepted": accepted,
        "refused": trials - accepted,
        "accept_rate": accepted / max(1, trials),
        "rows": rows,
        "wall_s": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> int:
    from skilladapt.cli import HelpFormatter

    p = argparse.ArgumentParser(
        prog="skilladapt bench rig-check",
        description=__doc__.splitlines()[0] + " (also python -m skilladapt.sim.rig_check)",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--object", default="hammer", help="a built-in object's name or a tool file (.toml / .json)")
    p.add_argument("--scene", type=Path, default=None, help="the scene deployed in (default: the collection's)")
    p.add_argument("--collect-scene", type=Path, default=None, help="the scene collected in (default: the default)")
    p.add_argument("--model-dir", type=Path, default=None, help="use these trained models' stored reference view")
    p.add_argument("--trials", type=int, default=20, help="deployments to check (default 20)")
    splits.add_split_arguments(p)
    p.add_argument("--out", type=Path, default=None, help="JSON path (default out/rig_check/<object>-<scene>.json)")
    p.add_argument("--publish", type=Path, default=None, metavar="DIR", help="also write DIR/rig_check.json")
    a = p.parse_args(argv)
    try:
        name = resolve_object(a.object)
        collect_scene = load_scene(a.collect_scene)
        deploy = load_scene(a.scene) if a.scene is not None else collect_scene
        ref = CameraReference.load(a.model_dir / "camera_reference") if a.model_dir is not None else None
        s = run(
            name,
            deploy_scene=deploy,
            collect_scene=collect_scene,
            reference=ref,
            trials=a.trials,
            seed=splits.run_seed_of(a),
        )
    except SkillAdaptError as exc:
        print(f"error: {exc}")
        return 2
    s |= {"split": a.split, "seed_index": a.seed, "scene_file": str(a.scene), "model_dir": str(a.model_dir)}
    tag = Path(a.scene).stem if a.scene is not None else "same"
    out = a.out or Path("out/rig_check") / f"{name}-{tag}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out, json.loads(json.dumps(s, default=float)))
    if a.publish is not None:
        a.publish.mkdir(parents=True, exist_ok=True)
        pub = a.publish / "rig_check.json"
        prev = json.loads(pub.read_text()) if pub.exists() else {}
        prev[f"{name}/{tag}"] = {k: v for k, v in s.items() if k != "rows"}
        atomic_write_json(pub, prev)
    what = "the collection's own scene" if s["same_rig"] else f"{a.scene}"
    print(
        f"{name}, deployed under {what}: the camera check accepted {s['accepted']} / {s['trials']} "
        f"({100 * s['accept_rate']:.0f} %), refused {s['refused']}; wrote {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
