"""Simulation benchmark: ``python -m skilladapt.sim.bench [--resolution 256 256] [--samples 60] [--json out.json]``.

Prints, for the scene with a small test tool grasped at the reference pose: RGB / depth /
segmentation render time at the chosen resolution (shadows off and on), the time-of-flight depth
frame per surface kind, physics steps per second, IK solve time, and self-supervised collection
samples per second (random EEF displacement around the reference pose by :meth:`SimRobot.teleport_eef_to`
plus one RGB render; target ≥ 15/s).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from skilladapt import se3
from skilladapt.errors import UnreachablePoseError
from skilladapt.sim.camera import SimCamera
from skilladapt.sim.robot import SimRobot, time_ik
from skilladapt.sim.scene import CameraConfig, SceneConfig, build_world


@dataclass
class _Stick:
    """Benchmark tool: an 18 cm handle with a head."""

    name: str = "bench_tool"
    surface: str = "matte"
    grasp_half_width_m: float = 0.01
    grasp_slide_range_m: float = 0.06
    symmetry_axis: None = None

    def add_to_body(self, body: mujoco.MjsBody) -> None:
        mat = {"matte": "sa_matte", "specular": "sa_metal", "transparent": "sa_glass"}[self.surface]
        body.add_geom(
            name=f"{self.name}_handle",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.09, 0.01, 0.012],
            material=mat,
            density=600,
            group=1,
        )
        body.add_geom(
            name=f"{self.name}_head",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[0.12, 0, 0],
            size=[0.03, 0.03, 0.03],
            material=mat,
            density=600,
            group=1,
        )


def _rate(fn, n: int) -> float:
    fn()  # warm-up
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n


def run(resolution: tuple[int, int] = (256, 256), samples: int = 60, frames: int = 20, seed: int = 0) -> dict:
    out: dict[str, object] = {"resolution": list(resolution)}
    cfg = SceneConfig(camera=CameraConfig(resolution=resolution))
    t = time.perf_counter()
    world = build_world(cfg, obj=_Stick())
    out["build_world_s"] = time.perf_counter() - t
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)

    cam = SimCamera(world, "rgb")
    out["rgb_ms"] = 1e3 * _rate(cam.render_rgb, frames)
    out["depth_true_ms"] = 1e3 * _rate(cam.render_depth_true, frames)
    out["segmentation_ms"] = 1e3 * _rate(cam.render_segmentation, frames)
    world.model.light_castshadow[0] = 1
    out["rgb_shadows_ms"] = 1e3 * _rate(cam.render_rgb, max(3, frames // 4))
    world.model.light_castshadow[0] = 0
    world.close()

    for surface in ("matte", "specular", "transparent"):
        with build_world(cfg, obj=_Stick(surface=surface)) as w:
            SimRobot(w).teleport_eef_to(w.T_world_ref)
            out[f"tof_depth_{surface}_ms"] = 1e3 * _rate(SimCamera(w, "depth").capture, frames)

    world = build_world(cfg, obj=_Stick())
    robot = SimRobot(world)
    robot.move_eef_to(world.T_world_ref)
    n_steps = 2000
    t = time.perf_counter()
    for _ in range(n_steps // 10):
        world.step(10)
    out["physics_steps_per_s"] = n_steps / (time.perf_counter() - t)
    out["physics_realtime_factor"] = out["physics_steps_per_s"] * world.model.opt.timestep  # type: ignore[operator]
    out.update(time_ik(world, n=100, seed=seed))

    # self-supervised collection: random displacement N around the reference, teleport, render
    cam = SimCamera(world, "rgb")
    rng = np.random.default_rng(seed)
    T_ref = world.T_world_ref
    got, skipped = 0, 0
    t = time.perf_counter()
    while got < samples:
        N = se3.random_uniform_box(rng, 0.05, np.radians(15))
        try:
            robot.teleport_eef_to(T_ref @ N)
        except UnreachablePoseError:
            skipped += 1
            continue
        cam.capture()
        got += 1
    dt = time.perf_counter() - t
    out["collection_samples_per_s"] = got / dt
    out["collection_unreachable"] = skipped
    # the coarse range of the paper (±30 cm / ±60° per axis): how many displacements are reachable
    ok = 0
    ik_t = time.perf_counter()
    for _ in range(50):
        N = se3.random_uniform_box(rng, 0.3, np.radians(60))
        ok += robot.ik.solve(T_ref @ N).success
    out["coarse_range_reachable"] = ok / 50
    out["coarse_range_ik_ms"] = 1e3 * (time.perf_counter() - ik_t) / 50
    world.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skilladapt.sim.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, nargs=2, default=(256, 256), metavar=("H", "W"))
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    res = run(tuple(args.resolution), args.samples, args.frames, args.seed)
    H, W = res["resolution"]  # type: ignore[misc]
    rows = [
        ("build_world", f"{res['build_world_s']:.2f} s"),
        (f"RGB render {H}x{W}", f"{res['rgb_ms']:.1f} ms  ({1e3 / res['rgb_ms']:.0f}/s)"),
        (f"RGB render {H}x{W}, shadows", f"{res['rgb_shadows_ms']:.1f} ms"),
        (f"depth render {H}x{W} (ideal)", f"{res['depth_true_ms']:.1f} ms  ({1e3 / res['depth_true_ms']:.0f}/s)"),
        ("segmentation render", f"{res['segmentation_ms']:.1f} ms"),
        ("ToF depth frame, matte", f"{res['tof_depth_matte_ms']:.1f} ms"),
        ("ToF depth frame, specular", f"{res['tof_depth_specular_ms']:.1f} ms"),
        ("ToF depth frame, transparent", f"{res['tof_depth_transparent_ms']:.1f} ms"),
        ("physics", f"{res['physics_steps_per_s']:.0f} steps/s ({res['physics_realtime_factor']:.1f}x real time)"),
        (
            "IK (±10 cm / ±20°)",
            f"{res['ik_ms']:.2f} ms, {res['ik_iters']:.1f} iterations, {100 * res['ik_success']:.0f}% solved",
        ),
        (
            "IK (±30 cm / ±60°)",
            f"{res['coarse_range_ik_ms']:.1f} ms, {100 * res['coarse_range_reachable']:.0f}% reachable",
        ),
        ("collection (teleport + RGB)", f"{res['collection_samples_per_s']:.1f} samples/s (target ≥ 15)"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
