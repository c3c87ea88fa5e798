"""Simulation benchmark: ``python -m skilladapt.sim.bench [--resolution 256 256] [--samples 60] [--json PATH]``
(``skilladapt sim-bench``).

Prints, for the scene with a small test tool grasped at the reference pose: the RGB render cost
with and without shadows and a table of it per shadow-map size (MuJoCo's
``visual.quality.shadowsize``) with one (key) or two (key and fill) shadow-casting lights; depth /
segmentation render time; the time-of-flight depth frame per surface kind; physics steps per
second; IK solve time; and self-supervised collection samples per second, with and without shadows
(target ≥ 15/s): a plain loop (random EEF displacement around the reference pose by
:meth:`SimRobot.teleport_eef_to` plus one camera capture) and :func:`skilladapt.learning.collect.collect`
itself (the same plus writing the dataset). Render times are :meth:`SimCamera.render_rgb`, the
renderer's output before the RGB sensor model, median over the frames after one warm-up.
Writes the results to ``docs/results/sim_bench.json`` (relative to the working directory) unless
``--json`` says otherwise (``--json ''``: nowhere).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from skilladapt.errors import UnreachablePoseError
from skilladapt.geometry import se3
from skilladapt.sim.camera import SimCamera
from skilladapt.sim.robot import SimRobot, time_ik
from skilladapt.sim.scene import CameraConfig, SceneConfig, build_world
from skilladapt.types import F64

#: the shadow set-ups :func:`shadow_table` measures: map sizes (texels per side) and shadow casters
SHADOW_MAP_SIZES = (256, 512, 1024, 2048, 4096)
SHADOW_LIGHTS = (1, 2)
DEFAULT_JSON = Path("docs/results/sim_bench.json")


@dataclass
class _Stick:
    """Benchmark tool: an 18 cm handle with a head."""

    name: str = "bench_tool"
    surface: Literal["matte", "specular", "transparent"] = "matte"
    grasp_half_width_m: float = 0.01
    grasp_slide_range_m: float = 0.06
    symmetry_axis: F64 | None = None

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


def _timed(fn) -> tuple[float, float]:
    """(wall, process CPU) seconds of one call; the CPU time counts every thread of this process
    (llvmpipe renders on its own threads) and not the other jobs sharing the machine."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def _summary_ms(walls: list[float], cpus: list[float]) -> dict[str, float]:
    return {
        "rgb_ms": 1e3 * float(np.median(walls)),
        "rgb_min_ms": 1e3 * float(np.min(walls)),
        "rgb_cpu_ms": 1e3 * float(np.median(cpus)),
    }


def shadow_table(scene: SceneConfig, frames: int, rounds: int = 4) -> list[dict[str, object]]:
    """RGB render cost (:meth:`SimCamera.render_rgb`, bench tool at the reference pose) per shadow
    set-up: no shadows, then every map size x number of casters. The set-ups are timed in
    ``rounds`` interleaved rounds of ``frames / rounds`` frames each (after one warm-up frame), so
    that a load change on a shared machine hits them alike; per set-up: median and minimum wall
    time, and median process CPU time, in milliseconds."""
    set_ups: list[tuple[bool, int | None, int]] = [(False, None, 0)]
    set_ups += [(True, size, n) for n in SHADOW_LIGHTS for size in SHADOW_MAP_SIZES]
    worlds, cams = [], []
    try:
        for shadows, size, n in set_ups:
            lighting = (
                scene.lighting if size is None else replace(scene.lighting, shadow_map_size=size, shadow_lights=n)
            )
            w = build_world(replace(scene, shadows=shadows, lighting=lighting), obj=_Stick())
            worlds.append(w)
            SimRobot(w).teleport_eef_to(w.T_world_ref)
            cams.append(SimCamera(w, "rgb"))
            cams[-1].render_rgb()  # warm-up: GL context, shadow map
        walls: list[list[float]] = [[] for _ in set_ups]
        cpus: list[list[float]] = [[] for _ in set_ups]
        per_round = max(1, -(-frames // rounds))
        for _ in range(rounds):
            for k, cam in enumerate(cams):
                for _ in range(per_round):
                    wall, cpu = _timed(cam.render_rgb)
                    walls[k].append(wall)
                    cpus[k].append(cpu)
    finally:
        for w in worlds:
            w.close()
    return [
        {"shadows": sh, "shadow_map_size": size, "shadow_lights": n, **_summary_ms(walls[k], cpus[k])}
        for k, (sh, size, n) in enumerate(set_ups)
    ]


def collect_rate(scene: SceneConfig, samples: int, seed: int = 0, obj=None, T_eef_obj=None) -> dict[str, float]:
    """Samples per second of :func:`skilladapt.learning.collect.collect` (RGB, teleporting moves, the dataset
    written to a temporary folder) on ``scene``, wall time including the reference frame; the
    process CPU milliseconds per sample; and the wall time between successive moves (one sample:
    move, capture, write), median and 10th percentile (``p10_samples_per_s`` = 1 / the fastest
    decile's time: on a machine shared with other jobs the fastest samples are the least contended
    ones, an optimistic figure, not a measurement of an idle machine). ``obj`` (default: the bench
    tool) is held at ``T_eef_obj``."""
    from skilladapt.learning.collect import collect

    obj = _Stick() if obj is None else obj
    with build_world(scene, obj=obj, T_eef_obj=T_eef_obj) as world, tempfile.TemporaryDirectory() as tmp:
        robot = SimRobot(world)
        camera = SimCamera(world, "rgb")
        camera.render_rgb()  # warm-up: GL context, shadow map
        stamps: list[float] = []

        def move(T: np.ndarray) -> None:
            stamps.append(time.perf_counter())
            robot.teleport_eef_to(T)

        t, c = time.perf_counter(), time.process_time()
        ds = collect(
            robot,
            camera,
            Path(tmp) / "data",
            n_samples=samples,
            modality="rgb",
            R_world_eef=world.T_world_ref,
            seed=seed,
            move=move,
            progress=False,
        )
        dt, dc = time.perf_counter() - t, time.process_time() - c
        # moves: the reference, one per sample (more when a draw is unreachable), the reference again
        per_sample = np.diff(stamps[1:]) if len(stamps) > 2 else np.array([dt])
        p10 = float(np.percentile(per_sample, 10))
        return {
            "samples": float(len(ds)),
            "seconds": dt,
            "samples_per_s": len(ds) / dt,
            "cpu_ms_per_sample": 1e3 * dc / len(ds),
            "median_ms_per_sample": 1e3 * float(np.median(per_sample)),
            "p10_ms_per_sample": 1e3 * p10,
            "p10_samples_per_s": 1.0 / p10,
        }


def _loop_rate(world, samples: int, seed: int) -> tuple[float, float, int]:
    """Teleport to a random displacement around the reference and capture one frame, ``samples``
    times: (samples per second, process CPU ms per sample, unreachable draws skipped)."""
    robot = SimRobot(world)
    cam = SimCamera(world, "rgb")
    rng = np.random.default_rng(seed)
    T_ref = world.T_world_ref
    robot.teleport_eef_to(T_ref)
    cam.capture()  # warm-up (GL context)
    got, skipped = 0, 0
    t, c = time.perf_counter(), time.process_time()
    while got < samples:
        N = se3.random_uniform_box(rng, 0.05, np.radians(15))
        try:
            robot.teleport_eef_to(T_ref @ N)
        except UnreachablePoseError:
            skipped += 1
            continue
        cam.capture()
        got += 1
    return got / (time.perf_counter() - t), 1e3 * (time.process_time() - c) / got, skipped


def run(resolution: tuple[int, int] = (256, 256), samples: int = 60, frames: int = 20, seed: int = 0) -> dict:
    out: dict[str, object] = {"resolution": list(resolution)}
    cfg = SceneConfig(camera=CameraConfig(resolution=resolution))
    t = time.perf_counter()
    world = build_world(cfg, obj=_Stick())
    out["build_world_s"] = time.perf_counter() - t
    robot = SimRobot(world)
    robot.teleport_eef_to(world.T_world_ref)

    cam = SimCamera(world, "rgb")
    out["depth_true_ms"] = 1e3 * _rate(cam.render_depth_true, frames)
    out["segmentation_ms"] = 1e3 * _rate(cam.render_segmentation, frames)
    world.close()
    # RGB render cost: the default set-up (shadows on), without shadows, and per shadow set-up
    lighting = cfg.lighting
    out["shadow_set_up"] = {
        "shadows": cfg.shadows,
        "shadow_map_size": lighting.shadow_map_size,
        "shadow_lights": lighting.shadow_lights,
    }
    table = shadow_table(cfg, frames)
    out["shadow_table"] = table
    chosen = table[0]
    if cfg.shadows:
        key = (lighting.shadow_map_size, lighting.shadow_lights)
        chosen = next(r for r in table if r["shadows"] and (r["shadow_map_size"], r["shadow_lights"]) == key)
    for name, row in (("rgb", chosen), ("rgb_no_shadows", table[0])):
        out[f"{name}_ms"] = row["rgb_ms"]
        out[f"{name}_min_ms"] = row["rgb_min_ms"]
        out[f"{name}_cpu_ms"] = row["rgb_cpu_ms"]
    out["rgb_shadows_ms"] = out["rgb_ms"]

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
    out["physics_realtime_factor"] = out["physics_steps_per_s"] * world.model.opt.timestep
    out.update(time_ik(world, n=100, seed=seed))

    # the coarse range of the paper (±30 cm / ±60° per axis): how many displacements are reachable
    rng = np.random.default_rng(seed)
    T_ref = world.T_world_ref
    ok = 0
    ik_t = time.perf_counter()
    for _ in range(50):
        N = se3.random_uniform_box(rng, 0.3, np.radians(60))
        ok += robot.ik.solve(T_ref @ N).success
    out["coarse_range_reachable"] = ok / 50
    out["coarse_range_ik_ms"] = 1e3 * (time.perf_counter() - ik_t) / 50
    world.close()

    # self-supervised collection, with and without shadows: the plain loop and skilladapt.learning.collect
    for key, scene in (("", cfg), ("_no_shadows", replace(cfg, shadows=False))):
        with build_world(scene, obj=_Stick()) as w:
            rate, cpu_ms, skipped = _loop_rate(w, samples, seed)
        out[f"collection{key}_samples_per_s"] = rate
        out[f"collection{key}_cpu_ms_per_sample"] = cpu_ms
        out[f"collection{key}_unreachable"] = skipped
        out[f"collect{key}"] = collect_rate(scene, samples, seed)
    out["environment"] = _environment()
    return out


def _environment() -> dict[str, object]:
    """Where the numbers come from: date, CPU, load, GL backend, versions."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cpu_count": os.cpu_count(),
        "load_average_1_5_15": [round(x, 2) for x in load],
        "machine": platform.machine(),
        "mujoco": mujoco.__version__,
        "mujoco_gl": os.environ.get("MUJOCO_GL", ""),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS", ""),
        "timing": "SimCamera.render_rgb (renderer output, before the RGB sensor model), median over frames",
    }


def _print(res: dict) -> None:
    H, W = res["resolution"]
    su = res["shadow_set_up"]
    chosen = f"{su['shadow_lights']} light(s), {su['shadow_map_size']}²" if su["shadows"] else "off"
    no_sh = res["rgb_no_shadows_ms"]
    rows = [
        ("build_world", f"{res['build_world_s']:.2f} s"),
        (
            f"RGB render {H}x{W}, shadows {chosen}",
            f"{res['rgb_ms']:.1f} ms median, {res['rgb_min_ms']:.1f} min, {res['rgb_cpu_ms']:.1f} CPU",
        ),
        (
            f"RGB render {H}x{W}, no shadows",
            f"{no_sh:.1f} ms median, {res['rgb_no_shadows_min_ms']:.1f} min, {res['rgb_no_shadows_cpu_ms']:.1f} CPU",
        ),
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
        (
            f"collection loop, shadows {chosen}",
            f"{res['collection_samples_per_s']:.1f} samples/s, {res['collection_cpu_ms_per_sample']:.0f} CPU ms each",
        ),
        (
            "collection loop, no shadows",
            f"{res['collection_no_shadows_samples_per_s']:.1f} samples/s, "
            f"{res['collection_no_shadows_cpu_ms_per_sample']:.0f} CPU ms each",
        ),
        (
            f"skilladapt.learning.collect, shadows {chosen}",
            f"{res['collect']['samples_per_s']:.1f} samples/s, {res['collect']['cpu_ms_per_sample']:.0f} CPU ms each "
            f"(target ≥ 15/s; fastest decile {res['collect']['p10_samples_per_s']:.1f}/s)",
        ),
        (
            "skilladapt.learning.collect, no shadows",
            f"{res['collect_no_shadows']['samples_per_s']:.1f} samples/s, "
            f"{res['collect_no_shadows']['cpu_ms_per_sample']:.0f} CPU ms each "
            f"(fastest decile {res['collect_no_shadows']['p10_samples_per_s']:.1f}/s)",
        ),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    t0 = res["shadow_table"][0]
    print(
        f"\nRGB render {H}x{W}, ms per frame: median wall / min wall / median CPU (all threads); "
        f"no shadows: {t0['rgb_ms']:.1f} / {t0['rgb_min_ms']:.1f} / {t0['rgb_cpu_ms']:.1f}"
    )
    sizes = sorted({r["shadow_map_size"] for r in res["shadow_table"] if r["shadows"]})
    print("shadow lights  " + "  ".join(f"{s:>17}" for s in sizes))
    for n in sorted({r["shadow_lights"] for r in res["shadow_table"] if r["shadows"]}):
        rows_n = {r["shadow_map_size"]: r for r in res["shadow_table"] if r["shadow_lights"] == n}
        cells = [
            f"{r['rgb_ms']:5.1f}/{r['rgb_min_ms']:5.1f}/{r['rgb_cpu_ms']:5.1f}" for r in (rows_n[s] for s in sizes)
        ]
        print(f"{n:>13}  " + "  ".join(f"{c:>17}" for c in cells))
    env = res["environment"]
    print(f"\n{env['cpu_count']} CPUs, load {env['load_average_1_5_15']}, MUJOCO_GL={env['mujoco_gl']}, {env['date']}")


def main(argv: list[str] | None = None) -> int:
    from skilladapt.cli import HelpFormatter

    ap = argparse.ArgumentParser(
        prog="skilladapt sim-bench",
        description="Simulation speed: render, physics, IK and collection rates (also python -m skilladapt.sim.bench).",
        formatter_class=HelpFormatter,
    )
    ap.add_argument(
        "--resolution", type=int, nargs=2, default=(256, 256), metavar=("H", "W"), help="image size (default 256 256)"
    )
    ap.add_argument("--samples", type=int, default=60, help="collection samples to time (default 60)")
    ap.add_argument("--frames", type=int, default=20, help="frames rendered per setting (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the poses (default 0)")
    ap.add_argument(
        "--json", default=str(DEFAULT_JSON), help=f"write the results here (default {DEFAULT_JSON}; '' = nowhere)"
    )
    args = ap.parse_args(argv)
    res = run(tuple(args.resolution), args.samples, args.frames, args.seed)
    _print(res)
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
