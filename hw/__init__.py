"""The actuator interface and its backends: the simulator, and a rig over the UDP protocol.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from models.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "Actuators": "hw.actuators",
    "SimActuators": "hw.sim_backend",
    "UdpActuators": "hw.adapter",
    "CanopenActuators": "hw.canopen_backend",
    "AdapterOptions": "hw.adapter",
    "Emulator": "hw.emulator",
    "EmulatorOptions": "hw.emulator",
    "RigSpec": "hw.rigs",
    "JointLimits": "hw.rigs",
    "rig_spec": "hw.rigs",
    "run_plan": "hw.runner",
    "RunOptions": "hw.runner",
    "RunStopped": "hw.runner",
    "plan_approach": "hw.approach",
    "load_key": "hw.protocol",
})
