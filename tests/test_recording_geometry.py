"""The 3-D views draw the scenes' own MuJoCo geometry: read back, every geom sits where
MuJoCo's kinematics put it (an independent computation: ``data.geom_xpos`` / ``geom_xmat``)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader

from sim.recording import decimate, open_recording, send_mujoco_geometry
from sim.scene import load_scene


def _rot(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = q_xyzw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("scene", ["belt_drive", "dual_arm", "dual_gantry"])
def test_recorded_geoms_sit_where_mujoco_puts_them(tmp_path, scene):
    sc = load_scene(scene)
    m = sc.model
    rng = np.random.default_rng(3)
    n = 30
    q = {}
    for name in sc.actuator_names:
        jid = m.joint(name).id
        lo, hi = m.jnt_range[jid] if m.jnt_limited[jid] else (-1.0, 1.0)
        q[name] = rng.uniform(lo, hi, n)
    t = np.arange(n) * 0.01
    idx = decimate(n, n)
    path = tmp_path / "geo.rrd"
    rec = open_recording("test_geo", path)
    drawn = send_mujoco_geometry(rec, "/w", scene, q, t, idx)
    rec.flush()
    rec.disconnect()
    assert drawn > 0
    poses, shapes = {}, {}
    for ch in RrdReader(path).stream():
        rb = ch.to_record_batch()
        cols = rb.schema.names
        if "Transform3D:translation" in cols:
            tr = [v for v in rb.column("Transform3D:translation").to_pylist()]
            qu = [v for v in rb.column("Transform3D:quaternion").to_pylist()]
            poses[ch.entity_path] = (tr, qu)
        for kind in ("Boxes3D", "Capsules3D", "Cylinders3D", "Ellipsoids3D"):
            for key in (f"{kind}:centers", f"{kind}:translations"):
                if key in cols:
                    shapes[ch.entity_path] = (kind, rb)
    d = mujoco.MjData(m)
    k = n - 1                                      # the last frame
    for name in sc.actuator_names:
        d.qpos[m.joint(name).qposadr[0]] = q[name][k]
    mujoco.mj_kinematics(m, d)
    checked = 0
    for ent, (kind, rb) in shapes.items():
        body_ent, gname = ent.rsplit("/", 1)
        tr, qu = poses[body_ent]
        p_body = np.asarray(tr[-1] if len(tr) > 1 else tr[0]).reshape(-1, 3)[0]
        r_body = _rot(np.asarray(qu[-1] if len(qu) > 1 else qu[0]).reshape(-1, 4)[0])
        if kind == "Capsules3D":
            base = np.asarray(rb.column("Capsules3D:translations").to_pylist()[0][0])
            gq = np.asarray(rb.column("Capsules3D:quaternions").to_pylist()[0][0])
            length = rb.column("Capsules3D:lengths").to_pylist()[0][0]
            center = base + _rot(gq) @ np.array([0.0, 0.0, 0.5 * length])
        else:
            center = np.asarray(rb.column(f"{kind}:centers").to_pylist()[0][0])
        world = p_body + r_body @ center
        # unnamed geoms are drawn as 'geom<id>'
        gid = int(gname[4:]) if gname.startswith("geom") and gname[4:].isdigit() else m.geom(gname).id
        np.testing.assert_allclose(world, d.geom_xpos[gid], atol=1e-6, err_msg=f"{scene} {gname}")
        checked += 1
    assert checked == drawn
