"""The twinrig command line, the rigs' CLI glue and the one pipeline.

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from models.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "play": "twinrig.pipeline",
    "measure": "twinrig.pipeline",
    "main": "twinrig.cli",
})
