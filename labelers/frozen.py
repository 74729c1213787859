"""Objects frozen for a grasp trial (``PhysicsSpec.isolate``; :meth:`labelers.physics.GraspSimulator._isolate`): their
mass and inertia scaled up at run time, with the constants MuJoCo derived from them at compile time scaled along."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import mujoco

#: Mass and inertia factor of a frozen object (:meth:`GraspSimulator._isolate`): heavy enough to stay put, light
#: enough for the noslip solver (10⁴ made pile trials diverge with noslip on; 10³ gives the outcomes of isolate 0).
FROZEN_MASS_SCALE = 1e3
#: mjModel fields that mj_setConst derives from body masses and inertias (see :func:`scale_derived`).
FROZEN_DERIVED = ("dof_M0", "dof_invweight0", "body_invweight0", "body_subtreemass")


def scale_derived(m: mujoco.MjModel, body: int, dof: int, scale: float) -> None:
    """Update the constants MuJoCo derived at compile time (``mj_setConst``) from the mass and inertia of a free
    ``body`` (a child of the world, free joint at ``dof``) after both were multiplied by ``scale`` at run time:
    the dofs' diagonal inertia ``dof_M0`` and the inverse weights scale with it, the subtree masses of the body and
    the world grow by the added mass. Exactly what ``mj_setConst`` recomputes, without its cost or its change of
    ``stat``. Without it a frozen object's dynamics are wrong: a lone free body spinning at (1, 2, 3) rad/s diverged
    within 0.5 s at ``scale`` 10³, and frozen pile objects drifted (> 5 mm in 30 of 209 trials, metres in some) (MuJoCo's "Inertia matrix is too close to
    singular" and "Nan, Inf or huge value in QACC" warnings)."""
    if dof >= 0:
        m.dof_M0[dof:dof + 6] *= scale
        m.dof_invweight0[dof:dof + 6] /= scale
    m.body_invweight0[body] /= scale
    added = float(m.body_subtreemass[body]) * (scale - 1.0)
    m.body_subtreemass[body] += added
    m.body_subtreemass[0] += added
