"""``skilladapt record`` and ``skilladapt eval-policy``: LeRobot policies on the simulated tasks.

``record``: demonstrations of a simulated task, written as a LeRobot dataset (v3).

The scripted demonstrator (:func:`skilladapt.sim.policy_env.expert_actions`) runs the task under its
skill grasp in :class:`~skilladapt.sim.policy_env.TaskEnv`, every episode with a new fixture pose and a
little noise on the executed actions (:class:`~skilladapt.integrations.lerobot.record.DemoNoise`);
:func:`~skilladapt.integrations.lerobot.record.record_episodes` writes the successful episodes with
LeRobot's ``LeRobotDataset``. Needs the LeRobot environment (Python >= 3.12, ``lerobot[dataset]``
0.6): ``PY=$(bash scripts/lerobot_env.sh | tail -n1)``, then ``$PY -m skilladapt.cli record ...``.

    skilladapt record --task peg_4mm --episodes 50 --out out/datasets/peg_4mm

``eval-policy``: a trained LeRobot policy (a ``pretrained_model`` folder that ``lerobot-train`` wrote)
run in :class:`~skilladapt.sim.policy_env.TaskEnv` for ``--episodes`` episodes of the ``--split`` seeds,
at the skill grasp (``--grasp skill``) or at new grasps (``--grasp sampled``, the paper's range: up to
10 cm along the handle and 90° about the closing axis), with the correction from ``--aligner``:

* ``none``: the policy as trained, from the EEF pose where the skill was taught to start (what it
  does under a new grasp without adaptation);
* ``learned``: the method: the object's alignment models (``--models``, or trained on first use
  under ``--artifacts``) align the skill grasp once and each deployment grasp, through the Robot /
  Camera protocols only, under a deployment lighting unlike the collection's; the arm is brought to
  the skill's start rewritten by that ``C`` (so the tool starts off the path by the ``C``'s error, as it
  would on a real rig) and the policy runs through
  :func:`~skilladapt.integrations.lerobot.adapt_policy` with that ``C``. An alignment the
  adapter refuses (low confidence) is an episode not run, counted as a failure (``refused``);
* ``oracle``: the same wrapping with the simulator's exact ``C`` (the ceiling).

It prints the success rate and writes every episode's record (``--out``, JSON).

    skilladapt eval-policy --policy out/act_peg/checkpoints/last/pretrained_model --task peg_4mm \
        --grasp sampled --aligner oracle --episodes 20
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path


def instruction(task_name: str) -> str:
    """The instruction stored as each episode's LeRobot ``task``."""
    from skilladapt.sim.policy_env import instruction as task_instruction
    from skilladapt.sim.tasks import get_task

    return task_instruction(get_task(task_name))


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    from skilladapt.sim.tasks import TASKS

    p.add_argument("--task", required=True, choices=list(TASKS), help="the simulated task")
    p.add_argument("--episodes", type=int, required=True, help="episodes the dataset must hold when done")
    p.add_argument("--out", type=Path, required=True, help="the dataset's folder (resumed when it holds one)")
    p.add_argument("--repo-id", default=None, help="the dataset's LeRobot repo id (default skilladapt/<task>)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fixture draws and the noise (default 0)")
    p.add_argument("--fps", type=int, default=10, help="actions per second (default 10)")
    p.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        default=(96, 128),
        help="the external camera's image (default 96 128; 0 0: no images)",
    )
    p.add_argument("--noise-mm", type=float, default=0.5, help="std of the executed actions' noise, mm (default 0.5)")
    p.add_argument("--noise-deg", type=float, default=0.2, help="the same in rotation, degrees (default 0.2)")
    p.add_argument(
        "--start-jitter",
        type=float,
        nargs=2,
        metavar=("MM", "DEG"),
        default=(0.0, 0.0),
        help="each episode starts up to this far off the path's first pose, per axis (default 0 0: on it)",
    )
    p.add_argument("--keep-failures", action="store_true", help="keep episodes the task judges failed")


def record_main(args: argparse.Namespace) -> int:
    import numpy as np

    from skilladapt.integrations.lerobot.record import DemoNoise, record_episodes
    from skilladapt.sim.policy_env import TaskEnv, expert_actions

    size = tuple(args.image_size)
    jitter = (args.start_jitter[0] * 1e-3, args.start_jitter[1])
    env = TaskEnv(
        args.task, fps=args.fps, image_size=None if min(size) <= 0 else size, start_jitter=jitter, seed=args.seed
    )
    try:
        report = record_episodes(
            env,
            expert_actions,
            episodes=args.episodes,
            root=args.out,
            repo_id=args.repo_id or f"skilladapt/{args.task}",
            task=instruction(args.task),
            seed=args.seed,
            noise=DemoNoise(args.noise_mm * 1e-3, float(np.radians(args.noise_deg))),
            keep_failures=args.keep_failures,
            robot_type="sawyer",
            progress=lambda s: print(s, flush=True),
        )
    finally:
        env.close()
    print(json.dumps(asdict(report), indent=2))
    return 0 if report.episodes >= args.episodes else 1


#: where eval-policy's C comes from (:class:`~skilladapt.sim.policy_deploy.AlignedEpisodes`; learned:
#: :class:`~skilladapt.sim.policy_deploy.LearnedCorrection`)
ALIGNERS = ("none", "learned", "oracle")


def add_eval_arguments(p: argparse.ArgumentParser) -> None:
    from skilladapt.sim.learning import DEFAULT_ROOT
    from skilladapt.sim.splits import add_split_arguments
    from skilladapt.sim.tasks import TASKS

    p.add_argument("--policy", type=Path, required=True, help="a pretrained_model folder written by lerobot-train")
    p.add_argument("--task", required=True, choices=list(TASKS), help="the simulated task")
    p.add_argument("--aligner", choices=ALIGNERS, default="learned", help="where C comes from (default learned)")
    p.add_argument("--grasp", choices=("skill", "sampled"), default="sampled", help="the grasp held (default sampled)")
    p.add_argument("--episodes", type=int, default=20, help="episodes (default 20)")
    add_split_arguments(p)
    p.add_argument("--models", type=Path, default=None, help="trained alignment models (learned; default: the cache)")
    p.add_argument("--modality", choices=("rgb", "depth", "rgbd"), default="depth", help="learned: camera streams")
    p.add_argument("--preset", default="default", help="learned: the models' preset (default default)")
    p.add_argument("--artifacts", type=Path, default=DEFAULT_ROOT, help="learned: cache of datasets and models")
    p.add_argument(
        "--min-confidence",
        type=float,
        default=None,
        help="learned: refuse alignments below this confidence (default: the adapter's; 0: measure every one)",
    )
    p.add_argument("--fps", type=int, default=10, help="the policy's rate; the dataset's (default 10)")
    p.add_argument("--out", type=Path, default=None, help="write the episodes' records here (JSON)")


def load_lerobot_policy(path: Path) -> tuple[object, object, object]:
    """``(policy, preprocessor, postprocessor)`` of a ``pretrained_model`` folder, on the CPU."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    from skilladapt.errors import InvalidInputError

    if not (Path(path) / "config.json").is_file():
        raise InvalidInputError(f"{path} is not a LeRobot pretrained_model folder (no config.json)")
    cfg = PreTrainedConfig.from_pretrained(str(path))
    cfg.device = "cpu"
    policy = get_policy_class(cfg.type).from_pretrained(str(path), config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(
        policy.config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    return policy, pre, post


def eval_main(args: argparse.Namespace) -> int:
    import time

    import numpy as np
    from lerobot.envs.utils import preprocess_observation

    from skilladapt.integrations.lerobot import AdaptedLeRobotPolicy, adapt_policy
    from skilladapt.io import atomic_write_json
    from skilladapt.sim.lighting import deployment_scene
    from skilladapt.sim.policy_deploy import AlignedEpisodes, LearnedCorrection
    from skilladapt.sim.policy_env import TaskEnv
    from skilladapt.sim.scene import SceneConfig
    from skilladapt.sim.splits import run_seed_of, split_seed
    from skilladapt.sim.tasks import get_task

    policy, pre, post = load_lerobot_policy(args.policy)
    cfg = policy.config  # type: ignore[attr-defined]
    images = [k for k in cfg.input_features if k.startswith("observation.images.")]
    size = tuple(cfg.input_features[images[0]].shape[1:]) if images else None
    run_seed = run_seed_of(args)
    scene = deployment_scene(SceneConfig(control_dt=get_task(args.task).dt), run_seed)
    env = TaskEnv(args.task, fps=args.fps, image_size=size, scene=scene, seed=run_seed)
    aligner: object = args.aligner
    if args.aligner == "learned":
        aligner = LearnedCorrection(
            env,
            modality=args.modality,
            models=args.models,
            preset=args.preset,
            artifacts=args.artifacts,
            min_confidence=args.min_confidence,
            seed=run_seed,
        )
    # each episode: the grasp aligned (or not), the arm started where its C puts the skill's start
    episodes = AlignedEpisodes(env, aligner)  # type: ignore[arg-type]
    text = instruction(args.task)
    records = []
    t0 = time.perf_counter()
    try:
        for k in range(args.episodes):
            seed = split_seed(args.split, args.seed + k)
            obs, info = episodes.reset(seed=seed, options={"grasp": args.grasp})
            rec: dict[str, object] = {
                "seed": seed,
                "grasp_change_mm": info["grasp_change_mm"],
                "grasp_change_deg": info["grasp_change_deg"],
                **{k: info[k] for k in ("C_error_mm", "C_error_deg") if k in info},
            }
            if episodes.refused is not None:  # the adapter refused the alignment: the episode is not run
                rec.update(success=False, refused=episodes.refused[:200])
                records.append(rec)
                continue
            if args.aligner == "none":
                actor: object = AdaptedLeRobotPolicy(policy, pre, post)  # its own pipelines, no skilladapt step
            else:
                actor = adapt_policy(
                    policy,
                    pre,
                    post,
                    correction=episodes.correction,
                    state_indices=range(6),
                    action_indices=range(6),
                )
            actor.reset()  # type: ignore[attr-defined]
            done = False
            while not done:
                batch = preprocess_observation(obs)
                batch["task"] = [text]
                action = actor.select_action(batch)  # type: ignore[attr-defined]
                a = np.asarray(action.detach().cpu().numpy(), float).reshape(-1)[:6]
                obs, _, terminated, truncated, info = episodes.step(a)
                done = terminated or truncated
            rec.update(success=bool(info["is_success"]), **{k: v for k, v in info.items() if k in ("rejected",)})
            rec["task_info"] = info.get("task_info", {})
            records.append(rec)
            print(
                f"episode {k + 1}/{args.episodes}: {'success' if rec['success'] else 'failure'} "
                f"(grasp change {rec['grasp_change_mm']:.0f} mm / {rec['grasp_change_deg']:.0f} deg)",
                flush=True,
            )
    finally:
        env.close()
    rate = float(np.mean([bool(r["success"]) for r in records])) if records else 0.0
    summary = {
        "task": args.task,
        "aligner": args.aligner,
        "min_confidence": args.min_confidence,
        "grasp": args.grasp,
        "split": args.split,
        "episodes": len(records),
        "success": rate,
        "policy": str(args.policy),
        "seconds": time.perf_counter() - t0,
    }
    print(json.dumps(summary))
    if args.out is not None:
        atomic_write_json(args.out, {"summary": summary, "episodes": records})
        print(f"wrote {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from skilladapt.cli import HelpFormatter

    ap = argparse.ArgumentParser(
        prog="skilladapt record", description=__doc__.split("\n")[0], formatter_class=HelpFormatter
    )
    add_record_arguments(ap)
    return record_main(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
