"""What a report is made from: a plan folder, a run folder, or a scenario folder of both.

:func:`open_source` reads the folder ``twinrig report`` is given:

- a **plan folder** (``plan.csv`` + ``plan.json``, docs/readings.md §3): the plan alone;
- a **run folder** (``run.csv`` + ``metrics.json``, from ``twinrig sim``, ``twinrig run`` on
  any backend, ``twinrig regress --out``): the run and, where it can be found, the plan it
  played — ``--plan DIR``, else the folder its metrics.json names (``meta.plan_folder``,
  written by ``twinrig sim`` and ``twinrig run``), else a plan folder next to it named
  ``plan`` (the layout of ``regress --out``) — which gives the limits and the provenance.
  A plan that is found is checked to be the one the run played (same rig, every commanded
  joint's command equal to the plan's column); without one the figures are drawn without the
  plan's limits and the page says so;
- a **scenario folder** (``plan/`` and ``run/`` inside, ``regress --out``);
- a run written into its own plan's folder (all four files): the run, with that plan.

Anything else is a :class:`models.errors.FileFormatError` in one line naming what was
expected.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import FileFormatError
from planners.plan import PLAN_CSV, PLAN_JSON, Plan
from sim.run import METRICS_JSON, RUN_CSV, Run

#: The key of a run's meta (metrics.json) that names the plan folder it played.
PLAN_FOLDER_KEY = "plan_folder"

EXPECTED = (f"a plan folder ({PLAN_CSV} + {PLAN_JSON}), a run folder ({RUN_CSV} + "
            f"{METRICS_JSON}) or a scenario folder of twinrig regress --out (plan/ and run/)")


@dataclass(frozen=True)
class ReportSource:
    """A plan and/or a run to report on.

    Attributes:
        kind: ``"plan"``, ``"run"`` or ``"scenario"``.
        folder: the folder given.
        plan: the plan (None for a run whose plan was not found).
        run: the run (None for a plan folder).
        plan_folder: where the plan was read from (None when none or in memory).
        metrics_doc: metrics.json as written (``meta``, ``metrics``, any ``units``), {} if none.
        notes: sentences the page shows (what is missing and why).
    """

    kind: str
    folder: Path | None
    plan: Plan | None
    run: Run | None
    plan_folder: Path | None = None
    metrics_doc: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def rig(self) -> str:
        if self.plan is not None:
            return self.plan.rig
        assert self.run is not None
        return self.run.rig


def with_plan_folder(run: Run, plan_folder: str | Path) -> Run:
    """``run`` with the plan folder it played recorded in its meta (:data:`PLAN_FOLDER_KEY`,
    an absolute path), so that its report finds the plan."""
    return replace(run, meta={**run.meta, PLAN_FOLDER_KEY: str(Path(plan_folder).resolve())})


def classify(folder: Path) -> str:
    """``"plan"``, ``"run"`` or ``"scenario"``; FileFormatError naming what was expected."""
    if not folder.exists():
        raise FileFormatError(f"report: {str(folder)!r} does not exist; expected {EXPECTED}")
    if not folder.is_dir():
        hint = ""
        if folder.name in (PLAN_CSV, PLAN_JSON, RUN_CSV, METRICS_JSON):
            hint = f" (give its folder, {str(folder.parent)!r})"
        raise FileFormatError(f"report: {str(folder)!r} is a file, not a folder{hint}; "
                              f"expected {EXPECTED}")
    if (folder / METRICS_JSON).is_file() or (folder / RUN_CSV).is_file():
        for name in (METRICS_JSON, RUN_CSV):
            if not (folder / name).is_file():
                raise FileFormatError(f"report: run folder {str(folder)!r} has no {name}; "
                                      f"expected {EXPECTED}")
        return "run"                        # (with its plan beside it if plan.json is there)
    if (folder / PLAN_JSON).is_file():
        return "plan"
    if (folder / "plan" / PLAN_JSON).is_file():
        return "scenario"
    if any((p / "plan" / PLAN_JSON).is_file() for p in folder.iterdir() if p.is_dir()):
        raise FileFormatError(f"report: {str(folder)!r} holds scenario folders (twinrig regress "
                              f"--out): give one of them, or use twinrig regress --report DIR; "
                              f"expected {EXPECTED}")
    raise FileFormatError(f"report: {str(folder)!r} has no {PLAN_JSON} or {METRICS_JSON}; "
                          f"expected {EXPECTED}")


def check_plan_of_run(plan: Plan, run: Run, where: str) -> None:
    """FileFormatError unless ``run`` played ``plan``: the same rig and, over the plan's
    samples, each commanded joint's command equal to the plan's column."""
    if run.rig and plan.rig != run.rig:
        raise FileFormatError(f"report: {where} is a {plan.rig!r} plan, the run is of rig "
                              f"{run.rig!r}: not the plan this run played")
    for j in plan.joints:
        if j not in run.actuated:
            raise FileFormatError(f"report: {where}: joint {j!r} is not one of the run's "
                                  f"actuated joints {list(run.actuated)}")
        n = min(plan.n, run.n)
        u, q = run.command(j)[:n], plan[j][:n]
        bad = np.flatnonzero(~np.isclose(u, q, rtol=1e-9, atol=1e-12))
        if bad.size:
            k = int(bad[0])
            raise FileFormatError(
                f"report: {where} is not the plan this run played: joint {j!r} is commanded "
                f"{u[k]:.9g} at sample {k} (t = {run.t[k]:.6g} s) in the run, {q[k]:.9g} in the plan")


def _metrics_doc(folder: Path) -> dict[str, Any]:
    try:
        doc = json.loads((folder / METRICS_JSON).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise FileFormatError(f"report: {folder / METRICS_JSON}: cannot be read ({e})") from None
    if not isinstance(doc, dict):
        raise FileFormatError(f"report: {folder / METRICS_JSON}: not a JSON object")
    return doc


def open_source(folder: str | Path, plan_folder: str | Path | None = None) -> ReportSource:
    """Read ``folder`` (and ``plan_folder``, the plan of a run folder) for a report."""
    folder = Path(folder)
    kind = classify(folder)
    if kind == "plan":
        if plan_folder is not None:
            raise FileFormatError(f"report: --plan is for a run folder; {str(folder)!r} is a "
                                  f"plan folder itself")
        return ReportSource("plan", folder, Plan.load(folder), None, folder)
    run_dir = folder / "run" if kind == "scenario" else folder
    if kind == "scenario" and not (run_dir / METRICS_JSON).is_file():
        # a scenario that is only planned (regress writes no run for it)
        return ReportSource("plan", folder, Plan.load(folder / "plan"), None, folder / "plan")
    run = Run.load(run_dir)
    doc = _metrics_doc(run_dir)
    notes: list[str] = []
    if plan_folder is not None:
        pdir: Path | None = Path(plan_folder)
        if not (pdir / PLAN_JSON).is_file():  # type: ignore[operator]
            raise FileFormatError(f"report: --plan {str(plan_folder)!r} is not a plan folder "
                                  f"(no {PLAN_JSON})")
    elif kind == "scenario":
        pdir = folder / "plan"
    elif (folder / PLAN_JSON).is_file():      # a run written into its plan's folder
        pdir = folder
    elif isinstance(run.meta.get(PLAN_FOLDER_KEY), str) and \
            (Path(run.meta[PLAN_FOLDER_KEY]) / PLAN_JSON).is_file():
        pdir = Path(run.meta[PLAN_FOLDER_KEY])
    elif (folder.parent / "plan" / PLAN_JSON).is_file():
        pdir = folder.parent / "plan"
    else:
        pdir = None
        if isinstance(run.meta.get(PLAN_FOLDER_KEY), str):
            notes.append(f"The plan folder this run was played from, "
                         f"{run.meta[PLAN_FOLDER_KEY]!r} (metrics.json), is no longer there.")
    plan = None
    if pdir is not None:
        plan = Plan.load(pdir)
        check_plan_of_run(plan, run, f"plan folder {str(pdir)!r}")
    else:
        notes.append("No plan folder was found for this run (give it with --plan DIR): the "
                     "plan's limits and provenance are not shown.")
    return ReportSource("scenario" if kind == "scenario" else "run", folder, plan, run, pdir,
                        doc, tuple(notes))
