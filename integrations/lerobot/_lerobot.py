"""The one place the LeRobot integration imports lerobot (and torch); without them, the same helpful
:class:`ImportError` as always, raised when a LeRobot-bound name of :mod:`skilladapt.integrations.lerobot`
is first used (its pure mapping, :mod:`.mapping`, needs neither)."""

from __future__ import annotations

try:
    import torch
    from lerobot.configs.types import PipelineFeatureType, PolicyFeature
    from lerobot.processor import (
        DataProcessorPipeline,
        NormalizerProcessorStep,
        ObservationProcessorStep,
        PolicyActionProcessorStep,
        ProcessorStepRegistry,
        RobotAction,
        RobotActionProcessorStep,
        RobotObservation,
        TransitionKey,
        UnnormalizerProcessorStep,
    )
except ImportError as exc:  # pragma: no cover - exercised only where lerobot is absent
    raise ImportError(
        "skilladapt.integrations.lerobot needs lerobot 0.6 (Python >= 3.12, torch<2.12; on this project's machines "
        "it lives in its own virtual environment): run scripts/lerobot_env.sh and use the python it prints, or "
        "`pip install 'skilladapt[lerobot]'`. Original error: " + str(exc)
    ) from exc


__all__ = [
    "DataProcessorPipeline",
    "NormalizerProcessorStep",
    "ObservationProcessorStep",
    "PipelineFeatureType",
    "PolicyActionProcessorStep",
    "PolicyFeature",
    "ProcessorStepRegistry",
    "RobotAction",
    "RobotActionProcessorStep",
    "RobotObservation",
    "TransitionKey",
    "UnnormalizerProcessorStep",
    "torch",
]
