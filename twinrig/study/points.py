"""One study point: plan + simulate + metrics, as a table row. What runs on a worker.

The functions here take the study as its plain dict (what the file holds) so that a Dask
worker gets a small picklable argument and parses it once per process; a row depends only on
the study and the point, never on where it ran.
"""

from __future__ import annotations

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


def evaluate_chunk(source: Mapping[str, Any], items: Sequence[tuple[int, Mapping[str, Any]]]
                   ) -> list[dict[str, Any]]:
    """Rows of the points ``items`` = [(index, values), ...] (a Dask task)."""
    st = study_from_source(source)
    return [evaluate(st, i, v) for i, v in items]
