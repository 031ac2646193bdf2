"""Plant models, parameter sets, the rig registry and the errors every layer raises.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from models.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "TwinrigError": "models.errors",
    "ParameterError": "models.errors",
    "InfeasibleError": "models.errors",
    "FileFormatError": "models.errors",
    "RigDescription": "models.rigs",
    "register": "models.rigs",
    "rig": "models.rigs",
    "BeltDriveParams": "models.belt",
    "ArmParams": "models.arm",
    "DualArmParams": "models.arm",
    "GantryParams": "models.gantry",
    "DualGantryParams": "models.gantry",
    "ChebyshevLowPass": "models.signal",
    "differentiate": "models.signal",
})
