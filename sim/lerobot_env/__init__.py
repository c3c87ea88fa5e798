"""The simulated tasks as a LeRobot environment: ``lerobot-eval --env.type=skilladapt``.

LeRobot's tools load this package when told where it is, and with it its modules: :mod:`.config`
registers the config ``skilladapt`` (:class:`~.config.SkillAdaptEnvConfig`) with LeRobot's
``EnvConfig`` registry, and the Gymnasium ids ``skilladapt/<task>`` (every task of
:mod:`skilladapt.sim.tasks`; :func:`skilladapt.sim.policy_env.register_envs`)::

    lerobot-eval --policy.path=<pretrained_model> --env.discover_packages_path=skilladapt.sim.lerobot_env \\
        --env.type=skilladapt --env.task=peg_12mm --env.grasp=sampled --env.aligner=oracle \\
        --eval.n_episodes=20 --eval.batch_size=1 --output_dir=out/eval_peg

Each episode runs through :class:`~skilladapt.sim.policy_deploy.AlignedEpisodes` with the config's
``aligner`` (``none``, ``oracle`` or ``learned``: the object's alignment models, ``--env.models`` or the
cache under ``--env.artifacts``), and the adapter's processor steps are LeRobot's environment
pre/post-processors (:meth:`~.config.SkillAdaptEnvConfig.get_env_processors`): the policy sees the
virtual EEF, its EEF targets are rewritten as ``T · C``, with ``C`` read from the episode at every
step. With an aligner other than ``none`` the batch is one environment (each has its own ``C``).

:mod:`.kinematics`: the simulated Sawyer's kinematics in the interface of LeRobot's ``RobotKinematics``,
for :func:`skilladapt.integrations.lerobot.joint_space_pipelines` and
:class:`skilladapt.integrations.lerobot.LeRobotArm`.

This package imports without LeRobot; :mod:`.config` needs it (LeRobot 0.6: the venv of
``scripts/lerobot_env.sh``).
"""
