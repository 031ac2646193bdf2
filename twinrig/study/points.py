"""One study point: plan + simulate + metrics, as a table row. What runs on a worker.

The functions here take the study as its plain dict (what the file holds) so that a Dask
worker gets a small picklable argument and parses it once per process; a row depends only on
the study and the point, never on where it ran.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from models.errors import InfeasibleError, TwinrigError
from twinrig.study.spec import Study, parse_study

#: the table's bookkeeping columns: the point index first, the outcome last
POINT, STATUS = "point", "status"

_PARSED: dict[str, Study] = {}


def study_from_source(source: Mapping[str, Any]) -> Study:
    """The :class:`Study` of a study dict, parsed once per process."""
    import hashlib
    import json

    key = hashlib.sha256(json.dumps(source, sort_keys=True).encode()).hexdigest()
    st = _PARSED.get(key)
    if st is None:
        st = _PARSED[key] = parse_study(source)
    return st


def _number(v: Any) -> Any:
    """A metric value as a table cell: None (e.g. a settling time never reached) is NaN."""
    if v is None:
        return math.nan
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    return v


def evaluate(study: Study, index: int, values: Mapping[str, Any]) -> dict[str, Any]:
    """The row of point ``index`` (axis values ``values``): its values, the metrics, the status.

    A point whose plan is refused (infeasible, or a spec the planner cannot take at these
    values) is a row with NaN metrics and the reason as its status, not a failed study."""
    row: dict[str, Any] = {POINT: int(index), **dict(values)}
    try:
        plan_kw, model, plant = study.resolve(values)
        m = study.rig.evaluate(study.planner, plan_kw, model, plant, study.settle)
        status = "ok"
    except InfeasibleError as e:
        m, status = {}, f"infeasible: {e}"
    except TwinrigError as e:
        m, status = {}, f"refused: {e}"
    for name in study.metrics:
        row[name] = _number(m.get(name))
    row[STATUS] = status
    return row


def _row(study: Study, index: int, values: Mapping[str, Any], m: Mapping[str, Any],
         status: str) -> dict[str, Any]:
    row: dict[str, Any] = {POINT: int(index), **dict(values)}
    for name in study.metrics:
        row[name] = _number(m.get(name))
    row[STATUS] = status
    return row


def evaluate_batched(study: Study, items: Sequence[tuple[int, Mapping[str, Any]]]
                     ) -> list[dict[str, Any]]:
    """Rows of ``items``, the points that share a plan (same plan fields and model) simulated
    together by the rig's batched rollout. Every point takes this path when batching is on —
    also one alone in its group — so a row never depends on which points shared its chunk.
    A group whose batch fails is played point by point (still batched, one at a time), so
    only the point that fails gets the error as its status."""
    rows: dict[int, dict[str, Any]] = {}
    groups: dict[Any, list[tuple[int, Mapping[str, Any], Any]]] = {}
    plans: dict[Any, tuple[dict[str, Any], Any]] = {}
    for i, v in items:
        try:
            plan_kw, model, plant = study.resolve(v)
        except TwinrigError as e:
            rows[i] = _row(study, i, v, {}, f"refused: {e}")
            continue
        key = (json.dumps(plan_kw, sort_keys=True), model)
        groups.setdefault(key, []).append((i, v, plant))
        plans[key] = (plan_kw, model)
    batch = study.rig.evaluate_batch
    assert batch is not None
    for key, members in groups.items():
        plan_kw, model = plans[key]
        tries = [members] if len(members) == 1 else [members] + [[mb] for mb in members]
        for group in tries:
            if all(i in rows for i, _, _ in group):
                continue
            try:
                ms = batch(study.planner, plan_kw, model, [p for _, _, p in group], study.settle)
            except InfeasibleError as e:
                status = f"infeasible: {e}"
            except TwinrigError as e:
                status = f"refused: {e}"
            else:
                for (i, v, _), m in zip(group, ms):
                    rows[i] = _row(study, i, v, m, "ok")
                break
            if len(group) == 1 or len(members) == 1:
                i, v, _ = group[0]
                rows[i] = _row(study, i, v, {}, status)
    return [rows[i] for i, _ in items]


def evaluate_chunk(source: Mapping[str, Any], items: Sequence[tuple[int, Mapping[str, Any]]],
                   batch: bool = True) -> list[dict[str, Any]]:
    """Rows of the points ``items`` = [(index, values), ...] (a Dask task): batched through
    the rig's rollout when ``batch`` and the rig has one, else one by one through the
    pipeline."""
    st = study_from_source(source)
    if batch and st.rig.evaluate_batch is not None:
        return evaluate_batched(st, items)
    return [evaluate(st, i, v) for i, v in items]
