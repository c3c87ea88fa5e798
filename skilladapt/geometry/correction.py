"""The corrective transform and how it rewrites end-effector commands (docs/design.md §2).

Frames: W world, E end-effector, O grasped object. ``S_eef_obj`` is the skill grasp,
``D_eef_obj`` the deployment grasp. An aligner returns, for the grasp currently held, the EEF
displacement ``X`` that aligns it to the object's reference grasp ``R_eef_obj``:
``X = R_eef_obj · grasp⁻¹``. With ``S_X`` (skill grasp) and ``D_X`` (deployment grasp)::

    C = S_X⁻¹ · D_X = S_eef_obj · D_eef_obj⁻¹

and commanding the EEF at ``T_world_eef · C`` puts the tool where the skill put it:
``T_world_eef · C · D_eef_obj = T_world_eef · S_eef_obj``. ``C`` depends on neither the reference
pose nor on ``T_world_eef``.

How each kind of command maps (all exact, property-tested in ``tests/test_correction.py``):

* absolute EEF pose target ``T_world_eef``        -> ``T_world_eef · C``
* EEF-frame delta between consecutive targets ``Δ`` -> ``C⁻¹ · Δ · C``
* EEF-frame (body) twist ``ξ = (v, w)``           -> ``Ad_{C⁻¹} ξ``
* measured EEF pose shown to a closed-loop policy  -> virtual EEF ``T_world_eef · C⁻¹``
* world-frame (spatial) twist                      -> unchanged for rotation, but the point it
  moves is the EEF origin; use :func:`adapt_world_twist`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.geometry import se3
from skilladapt.types import F64


def corrective_transform(S_X: ArrayLike, D_X: ArrayLike) -> F64:
    """``C_eef = S_X⁻¹ · D_X`` from the skill-grasp and deployment-grasp alignments."""
    S = se3.check_rigid(S_X, "S_X (skill-grasp alignment)")
    D = se3.check_rigid(D_X, "D_X (deployment-grasp alignment)")
    return se3.inverse(S) @ D


def corrective_from_grasps(S_eef_obj: ArrayLike, D_eef_obj: ArrayLike) -> F64:
    """``C = S_eef_obj · D_eef_obj⁻¹`` when both grasps are known (the oracle, tests)."""
    S = se3.check_rigid(S_eef_obj, "S_eef_obj (skill grasp)")
    D = se3.check_rigid(D_eef_obj, "D_eef_obj (deployment grasp)")
    return S @ se3.inverse(D)


def adapt_pose(T_world_eef: ArrayLike, C_eef: ArrayLike) -> F64:
    """Absolute EEF target(s) ``(..., 4, 4)`` -> ``T_world_eef · C``."""
    return se3.compose(T_world_eef, C_eef)


def virtual_eef(T_world_eef: ArrayLike, C_eef: ArrayLike) -> F64:
    """Where the EEF would be, for the current tool pose, under the skill grasp: ``T_world_eef · C⁻¹``."""
    return se3.compose(T_world_eef, se3.inverse(C_eef))


def adapt_delta(delta_eef: ArrayLike, C_eef: ArrayLike) -> F64:
    """EEF-frame displacement(s) between consecutive targets -> ``C⁻¹ · Δ · C``."""
    C = se3._as_f64(C_eef)
    return se3.inverse(C) @ se3._as_f64(delta_eef) @ C


def adapt_twist(twist_eef: ArrayLike, C_eef: ArrayLike) -> F64:
    """EEF-frame (body) twist(s) ``(..., 6)`` ordered ``(v, w)`` -> ``Ad_{C⁻¹} ξ``."""
    Ad = se3.adjoint(se3.inverse(C_eef))
    xi = se3._as_f64(twist_eef)
    return xi @ Ad.T


def adapt_world_twist(twist_world: ArrayLike, T_world_eef: ArrayLike, C_eef: ArrayLike) -> F64:
    """A twist ``(v, w)`` commanded in the world frame at the EEF origin (LeRobot-style ``ee.vx``),
    for the EEF at ``T_world_eef`` (the measured real EEF), rewritten for the real EEF.

    The skill meant the virtual EEF ``T_world_eef · C⁻¹`` to move with linear velocity ``v`` and
    angular velocity ``w``. The real EEF origin is offset from the virtual one by
    ``r = p_real - p_virtual`` (world frame), so it must move with ``v + w × r``; ``w`` is unchanged.
    """
    T = se3._as_f64(T_world_eef)
    xi = se3._as_f64(twist_world)
    p_virtual = virtual_eef(T, C_eef)[..., :3, 3]
    r = T[..., :3, 3] - p_virtual
    v = xi[..., :3] + np.cross(xi[..., 3:], r)
    return np.concatenate([v, xi[..., 3:]], axis=-1)
