"""The thesis's planners and ours: specifications in, a Plan out (``planners.api``).

The public names below are imported on first use (PEP 562), so importing the package stays
cheap (``twinrig --help`` imports no rig, no MuJoCo).
"""

from models.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "Plan": "planners.plan",
    "PlanResult": "planners.api",
    "ProgressReport": "planners.api",
    "PlannerInfo": "planners.api",
    "planner": "planners.api",
    "planners": "planners.api",
    "planner_names": "planners.api",
    "BeltMoveSpec": "planners.belt",
    "TwoStageSpec": "planners.two_stage",
    "SingleArmSpec": "planners.arm_single",
    "Locus": "planners.locus",
    "s_locus": "planners.locus",
    "v_locus": "planners.locus",
    "csv_locus": "planners.locus",
})
