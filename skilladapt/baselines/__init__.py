"""Baselines of the paper's experiments: ICP, coloured ICP (Open3D) and feature correspondences.

They need depth and the camera calibration; the learned aligner needs neither. Open3D is an
optional dependency (``pip install skilladapt[baselines]``), imported only when ICP runs.
"""

from skilladapt.baselines.aligners import RegistrationAligner

__all__ = ["RegistrationAligner"]
