"""Scenes: MJCF rigs from ``scenes/`` compiled once, with names resolved to indices once.

A :class:`Scene` wraps a compiled ``mujoco.MjModel`` of one rig scene (``scenes/<name>.xml``),
with the index of every named joint (qpos/qvel address) and actuator resolved at load time.
Loading fails (:class:`SceneError`) on a missing or malformed file; stepping fails on any
MuJoCo warning (see :func:`check_warnings`), the dm_control rule: raise rather than return
garbage from an unstable simulation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from models.errors import FileFormatError, TwinrigError


class SceneError(FileFormatError):
    """A scene file is missing, malformed or does not match its parameter set."""


class SimulationError(TwinrigError):
    """MuJoCo warned during a run (instability, bad accelerations, ...)."""


def scenes_dir() -> Path:
    """The folder of rig scenes: ``$TWINRIG_SCENES`` or ``scenes/`` at the project root."""
    env = os.environ.get("TWINRIG_SCENES")
    return Path(env) if env else Path(__file__).resolve().parent.parent / "scenes"


def scene_path(name: str) -> Path:
    """``scenes/<name>.xml`` for a bare name, else ``name`` itself as a path."""
    p = Path(name)
    if p.suffix == ".xml" or p.parent != Path("."):
        return p
    return scenes_dir() / f"{name}.xml"


def list_scenes() -> list[Path]:
    """Every composed rig scene (top-level ``scenes/*.xml``)."""
    return sorted(scenes_dir().glob("*.xml"))


@dataclass(frozen=True)
class Scene:
    """A compiled rig scene with names resolved to indices.

    Attributes:
        name: scene name (file stem).
        model: the compiled model (do not mutate; make a new Scene instead).
        joint_names: names of the 1-DoF joints (hinge/slide), in qpos order.
        qpos_adr: (n_joints,) qpos address of each joint. dof_adr: (n_joints,) qvel address.
        actuator_names: actuator names, in ctrl order.
        actuator_joint: (n_act,) index into ``joint_names`` of the joint each actuator drives.
    """

    name: str
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_names: tuple[str, ...]
    actuator_joint: np.ndarray
    _index: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def physics_dt(self) -> float:
        """The physics time step, s."""
        return float(self.model.opt.timestep)

    def joint_index(self, name: str) -> int:
        """Index of joint ``name`` in ``joint_names``; SceneError naming the choices if absent."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise SceneError(
                f"scene {self.name!r} has no joint {name!r}; joints: {list(self.joint_names)}") from None

    def actuator_index(self, name: str) -> int:
        try:
            return self.actuator_names.index(name)
        except ValueError:
            raise SceneError(f"scene {self.name!r} has no actuator {name!r}; actuators: "
                             f"{list(self.actuator_names)}") from None


def load_scene(name: str | Path, edit: Callable[[mujoco.MjSpec], None] | None = None) -> Scene:
    """Compile ``scenes/<name>.xml`` (or a path), optionally editing its MjSpec first.

    Args:
        name: scene name (``"belt_drive"``) or path to an MJCF file.
        edit: called with the parsed ``MjSpec`` before compiling, e.g. to apply a parameter
            set other than the one written in the file.
    Raises:
        SceneError: the file is missing or MuJoCo cannot parse/compile it.
    """
    path = scene_path(str(name))
    if not path.is_file():
        avail = [p.stem for p in list_scenes()]
        raise SceneError(f"scene {str(name)!r} not found at {path}; available: {avail}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        if edit is not None:
            edit(spec)
        model = spec.compile()
    except (ValueError, mujoco.FatalError) as e:  # MuJoCo reports parse/compile errors so
        raise SceneError(f"scene {path}: {e}") from None
    if model is None:
        raise SceneError(f"scene {path}: MuJoCo failed to compile it")
    return scene_from_model(path.stem, model)


def scene_from_model(name: str, model: mujoco.MjModel) -> Scene:
    """Resolve names to indices for an already compiled model."""
    names, qadr, dadr = [], [], []
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            names.append(model.joint(j).name)
            qadr.append(model.jnt_qposadr[j])
            dadr.append(model.jnt_dofadr[j])
    act_names, act_joint = [], []
    for a in range(model.nu):
        act_names.append(model.actuator(a).name)
        if int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise SceneError(f"scene {name!r}: actuator {model.actuator(a).name!r} does not "
                             "drive a joint (only joint actuators are supported)")
        jname = model.joint(model.actuator_trnid[a, 0]).name
        act_joint.append(names.index(jname))
    return Scene(name, model, tuple(names), np.array(qadr, int), np.array(dadr, int),
                 tuple(act_names), np.array(act_joint, int))


def check_warnings(data: mujoco.MjData, where: str = "") -> None:
    """Raise :class:`SimulationError` if MuJoCo raised any warning on ``data``."""
    hits = [(mujoco.mjtWarning(i).name, int(w.number), int(w.lastinfo))
            for i, w in enumerate(data.warning) if w.number > 0]
    if hits:
        desc = ", ".join(f"{n} x{c} (info {info})" for n, c, info in hits)
        at = f" {where}" if where else ""
        raise SimulationError(f"MuJoCo warned{at} at t = {data.time:.6g} s: {desc}; "
                              "the simulation is not trustworthy (unstable or ill-posed)")


def scene_for_plan(plan) -> Scene:
    """The scene a plan of a registered rig runs on (:mod:`models.rigs`): the rig's own
    ``scene_for`` where it writes the plan's parameters into the scene (the belt), else its
    scene file as it is. The one place every player (``twinrig sim``, ``run``, ``regress``,
    ``compare``, the dm_control environments) gets its scene from."""
    from models import rigs

    desc = rigs.rig(plan.rig)
    if desc.scene_for:
        return rigs.resolve(desc.scene_for)(plan)
    return load_scene(desc.scene)
