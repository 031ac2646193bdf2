"""The belt scene's numbers ↔ :class:`models.belt.BeltDriveParams` (docs/readings.md §1.1 reading).

Belt = fixed tendon ``belt.belt`` (θ_M − θ_L) with stiffness K_L; D_L = damping of joint
``belt.load``; servo = position actuator ``belt.motor`` with kp = K_p·K_vg, kv = K_vg;
J_M, J_L = the pulley bodies' inertia about their hinge axis (z).
"""

from __future__ import annotations

import mujoco
import numpy as np

from models.belt import BeltDriveParams
from planners.plan import Plan, rig_params
from sim.scene import Scene, SceneError, load_scene

SCENE = "belt_drive"
PREFIX = "belt."


def apply_belt_params(spec: mujoco.MjSpec, p: BeltDriveParams) -> None:
    """Write a parameter set into the belt scene's spec (before compiling)."""
    try:
        spec.tendon(PREFIX + "belt").stiffness[0] = p.K_L
        spec.joint(PREFIX + "load").damping[0] = p.D_L
        act = spec.actuator(PREFIX + "motor")
        motor_body = spec.body(PREFIX + "motor_pulley")
        load_body = spec.body(PREFIX + "load_pulley")
    except (AttributeError, TypeError, KeyError) as e:
        raise SceneError(f"belt scene lacks an element the parameters map to: {e}") from None
    if act is None or motor_body is None or load_body is None:
        raise SceneError("belt scene lacks belt.motor actuator or pulley bodies")
    act.gainprm[0] = p.servo_kp
    act.biasprm[1] = -p.servo_kp
    act.biasprm[2] = -p.servo_kv
    for body, J in ((motor_body, p.J_M), (load_body, p.J_L)):
        body.inertia = np.array([0.6 * J, 0.6 * J, J])
        body.explicitinertial = True


def belt_params_of(model: mujoco.MjModel) -> BeltDriveParams:
    """Read the parameter set a compiled belt scene embodies (for checks)."""
    t = model.tendon(PREFIX + "belt")
    a = model.actuator(PREFIX + "motor")
    jm = model.body(PREFIX + "motor_pulley")
    jl = model.body(PREFIX + "load_pulley")
    kp = float(a.gainprm[0])
    kv = float(-a.biasprm[2])
    if abs(-a.biasprm[1] - kp) > 1e-12 * max(1.0, kp):
        raise SceneError("belt.motor actuator is not a position servo (biasprm[1] != -gainprm[0])")
    return BeltDriveParams(K_p=kp / kv, K_vg=kv, K_L=float(model.tendon_stiffness[t.id]),
                           D_L=float(model.joint(PREFIX + "load").damping[0]),
                           J_M=float(jm.inertia[2]) + float(model.joint(PREFIX + "motor").armature[0]),
                           J_L=float(jl.inertia[2]) + float(model.joint(PREFIX + "load").armature[0]))


def load_belt_scene(params: BeltDriveParams | None = None) -> Scene:
    """The belt scene, with ``params`` written into it when given (else the file's numbers)."""
    if params is None:
        return load_scene(SCENE)
    return load_scene(SCENE, edit=lambda spec: apply_belt_params(spec, params))


def scene_for_plan(plan: Plan) -> Scene:
    """The belt scene carrying a belt plan's parameter set (``plan.params["rig"]``, or
    ``"belt"`` in older folders: :func:`planners.plan.rig_params`); the file's own numbers
    when the plan names none or the defaults."""
    p = rig_params(plan, BeltDriveParams, BeltDriveParams())
    return load_belt_scene(None if p == BeltDriveParams() else p)
