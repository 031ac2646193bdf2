"""MuJoCo scenes, the simulator, runs and their metrics, Rerun recordings, dm_control.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from models.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "Scene": "sim.scene",
    "load_scene": "sim.scene",
    "scene_for_plan": "sim.scene",
    "Simulator": "sim.simulator",
    "simulate": "sim.simulator",
    "Run": "sim.run",
    "make_env": "sim.dm_env",
})
