"""Rerun recordings: shared helpers (bulk columns, files, viewer) and reading a recording back.

Every series is sent with ``rr.send_columns`` in one call per entity (never one call per
sample) on the ``time`` timeline (simulated time, as a duration). Recordings are written to a
``.rrd`` file headless; ``spawn=True`` then opens that file in the viewer (:mod:`sim.viewer`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from models.errors import TwinrigError

TIMELINE = "time"


class RecordingError(TwinrigError):
    """A recording could not be written, opened or read."""


def open_recording(app_id: str, path: str | Path | None, spawn: bool = False,
                   blueprint: rrb.Blueprint | None = None) -> rr.RecordingStream:
    """A new recording stream writing to ``path`` with ``blueprint`` as its default layout.

    ``spawn`` asks :func:`close_recording` to open the finished file in the viewer
    (:mod:`sim.viewer`: detached, never waited on, not at all without a display), so it needs
    ``path``: the viewer is never streamed to directly (a viewer that dies must not leave the
    recording waiting).
    """
    if spawn and path is None:
        raise RecordingError("spawn=True opens the recording's file in the viewer: pass a path")
    rec = rr.RecordingStream(app_id)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        rec.save(str(path), default_blueprint=blueprint)
    return rec


def close_recording(rec: rr.RecordingStream, path: str | Path | None,
                    spawn: bool = False) -> None:
    """Flush and close ``rec``; with ``spawn``, open ``path`` in the viewer
    (:func:`sim.viewer.show`: it says on stderr what it did, or what to do instead)."""
    rec.flush()
    rec.disconnect()
    if spawn and path is not None:
        from sim.viewer import show

        show(path)


def time_column(t: np.ndarray) -> rr.TimeColumn:
    """Simulated time (s) as the ``time`` duration timeline."""
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t, float))


def send_scalars(rec: rr.RecordingStream, entity: str, t: np.ndarray, values: np.ndarray,
                 name: str | None = None, color: Sequence[int] | None = None) -> None:
    """One scalar series (N,) at ``entity``, in one bulk call, with an optional static style."""
    v = np.asarray(values, float)
    if name is not None or color is not None:
        rec.log(entity, rr.SeriesLines(names=None if name is None else [name],
                                       colors=None if color is None else [color]), static=True)
    rr.send_columns(entity, indexes=[time_column(t)], columns=rr.Scalars.columns(scalars=v),
                    recording=rec)


def send_limit(rec: rr.RecordingStream, entity: str, t: np.ndarray, value: float,
               name: str = "limit") -> None:
    """A constant limit line over the run's time span (two samples suffice)."""
    t = np.asarray(t, float)
    send_scalars(rec, entity, np.array([t[0], t[-1]]), np.array([value, value]), name=name,
                 color=(200, 60, 60))


def send_text(rec: rr.RecordingStream, entity: str, text: str) -> None:
    rec.log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def decimate(n: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread samples of ``n`` (first and last kept)."""
    if n <= max_points:
        return np.arange(n)
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
    return idx


GREY, BLUE, ORANGE, GREEN, RED = (150, 150, 150), (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)


def send_planar_strip(rec: rr.RecordingStream, entity: str, x: np.ndarray, y: np.ndarray,
                 color: Sequence[int], label: str, radius: float = 0.0001,
                 max_points: int = 4000) -> None:
    """A static planar polyline (x, y in m, their true values) in the z = 0 plane, for a
    :func:`plane_view` (Rerun's 2-D views draw y down and cannot be turned: rerun-io/rerun
    #1387, so a plane is drawn in 3-D, seen from +z with y up on the screen)."""
    idx = decimate(np.asarray(x).size, max_points)
    x, y = np.asarray(x, float)[idx], np.asarray(y, float)[idx]
    pts = np.column_stack([x, y, np.zeros_like(x)])
    rec.log(entity, rr.LineStrips3D([pts], colors=[color], labels=[label], radii=[radius]),
            static=True)


def plane_view(origin: str, name: str, x_range: tuple[float, float],
               y_range: tuple[float, float]) -> rrb.Spatial3DView:
    """A 3-D view of the x–y plane seen from +z, x to the right and y up on the screen, framing
    the box ``x_range`` × ``y_range`` (m): planar loci drawn by :func:`send_planar_strip` keep
    their true coordinates (hovering a point shows them) and the world's y points up."""
    cx, cy = 0.5 * (x_range[0] + x_range[1]), 0.5 * (y_range[0] + y_range[1])
    span = max(x_range[1] - x_range[0], y_range[1] - y_range[0], 1e-6)
    return rrb.Spatial3DView(
        origin=origin, name=name,
        eye_controls=rrb.EyeControls3D(kind=rrb.components.Eye3DKind.Orbital,
                                       position=(cx, cy, 2.0 * span), look_target=(cx, cy, 0.0),
                                       eye_up=(0.0, 1.0, 0.0)),
        line_grid=rrb.LineGrid3D(visible=True, spacing=float(10 ** np.floor(np.log10(span / 2))),
                                 plane=rr.components.Plane3D.XY))


def unit_label(text: str, unit: str) -> str:
    """``text`` with its unit, the way every series and time-series view names it:
    ``"motor θ_M (rad)"``; :func:`label_unit` reads it back."""
    return f"{text} ({unit})"


def label_unit(label: str) -> str | None:
    """The unit at the end of a :func:`unit_label` (None when it names none)."""
    label = label.rstrip()
    if not label.endswith(")") or "(" not in label:
        return None
    return label[label.rindex("(") + 1:-1].strip() or None


def planned_derivatives(q: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of planned positions ``q`` (N,) sampled every ``ts`` s, both
    (N,) at the plan's own instants t_k = k·ts, in q's unit/s and unit/s².

    ``v[k] = (q[k+1] − q[k−1]) / (2 ts)`` and ``a[k] = (q[k+1] − 2 q[k] + q[k−1]) / ts²`` with
    ``q[−1] = q[0]`` and ``q[N] = q[N−1]``: the rig holds the first command before t = 0 and the
    last after the end, as the simulator plays a plan. Central differences are the derivative
    at t_k itself (exact for a parabola), so the planned velocity lines up in time with the
    planned position, the planned acceleration and the measured velocity (MuJoCo's ``qvel`` at
    t_k; derived velocities use central differences too, ``models.signal.differentiate``).
    A one-sided difference drawn at t_k — the forward one of the thesis's eq. 3.11 or the
    backward one of eqs 4.16–4.17 — is the velocity half a sample later or earlier. The
    acceleration is the thesis's second difference (eqs 3.15, 4.16–4.17) with rest at both ends
    (``planners.arm_single.joint_motion_metrics``, ``planners.gantry_common.second_differences``).
    """
    q = np.asarray(q, float)
    qp = np.concatenate([q[:1], q, q[-1:]])
    return (qp[2:] - qp[:-2]) / (2.0 * ts), (qp[2:] - 2.0 * qp[1:-1] + qp[:-2]) / ts ** 2


def send_path3d(rec: rr.RecordingStream, entity: str, x: np.ndarray, y: np.ndarray,
                color: Sequence[int], radius: float, label: str, max_points: int = 4000) -> None:
    """A static 3-D polyline in the z = 0 plane (x, y in m), at most ``max_points`` points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    pts = np.column_stack([x, y, np.zeros_like(x)])[decimate(x.size, max_points)]
    rec.log(entity, rr.LineStrips3D([pts], colors=[color], radii=[radius], labels=[label]),
            static=True)


def send_strips_over_time(rec: rr.RecordingStream, entity: str, index: Sequence[rr.TimeColumn],
                          strips: Sequence[np.ndarray], color: Sequence[int],
                          radius: float) -> None:
    """One 3-D line strip per frame of ``index`` (each (P, 3), m), in one bulk call, with a
    static colour and radius."""
    rr.send_columns(entity, indexes=index,
                    columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)),
                    recording=rec)
    rec.log(entity, rr.LineStrips3D.from_fields(colors=[color], radii=[radius]), static=True)


def send_points_over_time(rec: rr.RecordingStream, entity: str, index: Sequence[rr.TimeColumn],
                          positions: np.ndarray, color: Sequence[int], radius: float) -> None:
    """One 3-D point per frame of ``index`` (positions (F, 3), m), in one bulk call."""
    rr.send_columns(entity, indexes=index, columns=rr.Points3D.columns(positions=positions),
                    recording=rec)
    rec.log(entity, rr.Points3D.from_fields(colors=[color], radii=[radius]), static=True)


def send_translations(rec: rr.RecordingStream, entity: str, index: Sequence[rr.TimeColumn],
                      translations: np.ndarray) -> None:
    """A frame translated (world-aligned) to ``translations`` (F, 3), m, at the frames of
    ``index``: the children logged under ``entity`` move with it."""
    rr.send_columns(entity, indexes=index,
                    columns=rr.Transform3D.columns(translation=translations), recording=rec)


def metrics_lines(metrics: Mapping[str, object]) -> list[str]:
    """A run's metrics as Markdown list items (floats to 6 significant digits)."""
    return [f"- {k}: {v:.6g}" if isinstance(v, float) else f"- {k}: {v}"
            for k, v in metrics.items()]


@lru_cache(maxsize=8)
def scene_model(scene: str):
    """The compiled MjModel of the registered ``scene`` (``sim.scene.load_scene``), compiled
    once per process: a recording reads it for body frames, geometry and force ranges, and
    must not change it."""
    from sim.scene import load_scene

    return load_scene(scene).model


def body_positions(scene: str, q: Mapping[str, np.ndarray], idx: np.ndarray,
                   bodies: Mapping[str, Sequence[str]]) -> dict[str, np.ndarray]:
    """World positions of named bodies of ``scene`` posed at the joint positions ``q`` (by
    joint name, each (N,)) at the samples ``idx`` (F,): ``{group: (F, len(names), 3)}``.

    The arms and gantries are drawn in 3-D from the compiled scene's own kinematics, so the
    recording shows exactly the geometry MuJoCo simulates.
    """
    import mujoco

    m = scene_model(scene)
    d = mujoco.MjData(m)
    ids = {g: [m.body(b).id for b in names] for g, names in bodies.items()}
    adr = {j: m.joint(j).qposadr[0] for j in q}
    out = {g: np.empty((idx.size, len(names), 3)) for g, names in bodies.items()}
    for f, k in enumerate(idx):
        for j, a in adr.items():
            d.qpos[a] = q[j][k]
        mujoco.mj_kinematics(m, d)
        for g in bodies:
            out[g][f] = d.xpos[ids[g]]
    return out


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternions → Rerun's (x, y, z, w), shape (..., 4)."""
    q = np.asarray(wxyz, float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _rotate(wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz
    r = np.array([x, y, z])
    return v + 2.0 * np.cross(r, np.cross(r, v) + w * v)


def send_mujoco_geometry(rec: rr.RecordingStream, root: str, scene: str,
                         q: Mapping[str, np.ndarray], t: np.ndarray, idx: np.ndarray) -> int:
    """The scene's own geometry (boxes, capsules, cylinders, spheres/ellipsoids), posed by
    MuJoCo's kinematics at the joint positions ``q`` (by name, each (N,)) at samples ``idx``.

    Each moving body is an entity ``{root}/{body}`` whose world pose is sent in one
    ``Transform3D`` column; its geoms are logged once, statically, in the body's frame, with the
    scene's sizes and colours. Planes and meshes are skipped. Returns the number of geoms drawn.
    """
    import mujoco

    m = scene_model(scene)
    d = mujoco.MjData(m)
    adr = {j: m.joint(j).qposadr[0] for j in q}
    F = idx.size
    xpos = np.empty((F, m.nbody, 3))
    xquat = np.empty((F, m.nbody, 4))
    for f, k in enumerate(idx):
        for j, a in adr.items():
            d.qpos[a] = q[j][k]
        mujoco.mj_kinematics(m, d)
        xpos[f], xquat[f] = d.xpos, d.xquat
    T = mujoco.mjtGeom
    drawn = 0
    for b in range(1, m.nbody):
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b
                 and int(m.geom_type[g]) not in (int(T.mjGEOM_PLANE), int(T.mjGEOM_MESH),
                                                  int(T.mjGEOM_HFIELD), int(T.mjGEOM_SDF))]
        if not geoms:
            continue
        name = m.body(b).name or f"body{b}"
        ent = f"{root}/{name}"
        moving = np.ptp(xpos[:, b], axis=0).max() > 0 or np.ptp(xquat[:, b], axis=0).max() > 0
        if moving:
            rr.send_columns(ent, indexes=[time_column(t[idx])],
                            columns=rr.Transform3D.columns(translation=xpos[:, b],
                                                           quaternion=_xyzw(xquat[:, b])),
                            recording=rec)
        else:
            rec.log(ent, rr.Transform3D(translation=xpos[0, b],
                                        quaternion=rr.Quaternion(xyzw=_xyzw(xquat[0, b]))),
                    static=True)
        for g in geoms:
            kind, size = int(m.geom_type[g]), m.geom_size[g]
            pos, quat = m.geom_pos[g], m.geom_quat[g]
            rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
            color = [tuple(int(255 * c) for c in rgba)]
            gname = m.geom(g).name or f"geom{g}"
            arch: rr.Boxes3D | rr.Capsules3D | rr.Cylinders3D | rr.Ellipsoids3D
            if kind == int(T.mjGEOM_BOX):
                arch = rr.Boxes3D(centers=[pos], half_sizes=[size], quaternions=[_xyzw(quat)],
                                  colors=color, fill_mode="solid")
            elif kind == int(T.mjGEOM_CAPSULE):
                base = pos + _rotate(quat, np.array([0.0, 0.0, -size[1]]))
                arch = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[base],
                                     quaternions=[_xyzw(quat)], colors=color)
            elif kind == int(T.mjGEOM_CYLINDER):
                arch = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos],
                                      quaternions=[_xyzw(quat)], colors=color, fill_mode="solid")
            elif kind in (int(T.mjGEOM_SPHERE), int(T.mjGEOM_ELLIPSOID)):
                radii = [size[0]] * 3 if kind == int(T.mjGEOM_SPHERE) else size
                arch = rr.Ellipsoids3D(centers=[pos], half_sizes=[radii],
                                       quaternions=[_xyzw(quat)], colors=color, fill_mode="solid")
            else:
                continue
            rec.log(f"{ent}/{gname}", arch, static=True)
            drawn += 1
    return drawn


def read_scalars(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read every scalar series of a ``.rrd`` file: ``{entity: (t (N,), values (N,))}``.

    Time is in seconds on the ``time`` timeline; used by tests and by ``twinrig`` tools that
    inspect a recording without the viewer.
    """
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"recording {str(path)!r} does not exist")
    try:
        reader = RrdReader(path)
        chunks = list(reader.stream())
    except Exception as e:  # the reader raises several types for a corrupt file
        raise RecordingError(f"{path}: cannot read the recording ({e})") from None
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for ch in chunks:
        if ch.is_static or TIMELINE not in ch.timeline_names:
            continue
        rb = ch.to_record_batch()
        if "Scalars:scalars" not in rb.schema.names:
            continue
        tcol = rb.column(TIMELINE).cast("int64").to_numpy() * 1e-9
        vals = np.array([v[0] if v else np.nan for v in rb.column("Scalars:scalars").to_pylist()])
        parts.setdefault(ch.entity_path, []).append((tcol, vals))
    out = {}
    for ent, lst in parts.items():
        t = np.concatenate([a for a, _ in lst])
        v = np.concatenate([b for _, b in lst])
        order = np.argsort(t, kind="stable")
        out[ent] = (t[order], v[order])
    return out


def list_entities(path: str | Path) -> list[str]:
    """Entity paths present in a ``.rrd`` file (static and temporal)."""
    from rerun.chunk import RrdReader

    return sorted({ch.entity_path for ch in RrdReader(Path(path)).stream()})


@dataclass(frozen=True)
class ViewInfo:
    """One view of a recording's stored blueprint (:func:`read_views`).

    Attributes:
        kind: Rerun's view class (``TimeSeries``, ``3D``, ``2D``, ``TextDocument``, ...).
        name: the title shown. origin: its space origin.
        query: its content rules (``$origin/**``, ``+ /a/**``, ``- /a/b``).
    """

    kind: str
    name: str
    origin: str
    query: tuple[str, ...]

    def contains(self, entity: str) -> bool:
        """Whether the view shows ``entity``: some inclusion rule matches it and no exclusion
        does (a rule ``P/**`` matches P and everything under it, any other rule P itself)."""
        inc = exc = False
        for rule in self.query:
            rule = rule.strip()
            sign = "+"
            if rule and rule[0] in "+-":
                sign, rule = rule[0], rule[1:].strip()
            rule = rule.replace("$origin", self.origin.rstrip("/") or "")
            hit = _rule_matches(rule, entity)
            if hit and sign == "+":
                inc = True
            elif hit:
                exc = True
        return inc and not exc


def _rule_matches(rule: str, entity: str) -> bool:
    rule = "/" + rule.strip("/") if rule.strip("/") else "/"
    entity = "/" + entity.strip("/")
    if rule.endswith("/**"):
        base = rule[:-3] or "/"
        return base == "/" or entity == base or entity.startswith(base + "/")
    return entity == rule


def read_views(path: str | Path) -> list[ViewInfo]:
    """The views of the default blueprint stored in a ``.rrd`` file that its layout shows
    (reachable from the viewport's root container), in no particular order."""
    import uuid

    from rerun.chunk import RrdReader

    reader = RrdReader(Path(path))
    stores = reader.blueprints()
    if not stores:
        raise RecordingError(f"{path}: holds no blueprint")
    cols: dict[str, dict[str, object]] = {}
    for ch in reader.stream(store=stores[0]):
        rb = ch.to_record_batch()
        d = cols.setdefault(ch.entity_path, {})
        for n in rb.schema.names:
            if ":" in n:
                v = rb.column(n).to_pylist()[-1]
                d[n] = v
    root = cols.get("/viewport", {}).get("ViewportBlueprint:root_container")
    if not root:
        raise RecordingError(f"{path}: its blueprint has no root container")
    todo = [f"container/{uuid.UUID(bytes=bytes(root[0]))}"]  # type: ignore[index]
    views: list[ViewInfo] = []
    while todo:
        item = todo.pop()
        d = cols.get("/" + item, {})
        if item.startswith("container/"):
            todo.extend(d.get("ContainerBlueprint:contents") or [])  # type: ignore[arg-type]
            continue
        q = cols.get(f"/{item}/ViewContents", {}).get("ViewContents:query")
        rules = [str(r) for r in q] if isinstance(q, list) and q else ["$origin/**"]
        views.append(ViewInfo(_first(d, "ViewBlueprint:class_identifier"),
                              _first(d, "ViewBlueprint:display_name"),
                              _first(d, "ViewBlueprint:space_origin"),
                              tuple(rules)))
    return views


def _first(d: Mapping[str, object], key: str) -> str:
    """The first value of a blueprint component read back, as text ("" when absent)."""
    v = d.get(key)
    return str(v[0]) if isinstance(v, list) and v else ""


def series_labels(path: str | Path) -> dict[str, str]:
    """The legend name of every scalar series of a ``.rrd`` file: ``{entity: name}``."""
    from rerun.chunk import RrdReader

    out: dict[str, str] = {}
    for ch in RrdReader(Path(path)).stream():
        rb = ch.to_record_batch()
        if "SeriesLines:names" in rb.schema.names:
            v = rb.column("SeriesLines:names").to_pylist()[-1]
            if v:
                out[ch.entity_path] = str(v[0])
    return out
