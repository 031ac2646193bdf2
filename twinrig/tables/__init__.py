"""The thesis's comparison tables, reproduced: each in a module of its own that ``twinrig
compare <rig>`` and ``bench/`` both import.

- :mod:`twinrig.tables.table_3_2`: the two arms, one robot vs the pair (Table 3.2, docs/readings.md §1.2);
- :mod:`twinrig.tables.table_4_3`: the two gantries, every planner on the S and the V
  (Table 4.3, whose numbers are lost from the extracted thesis).

Each module computes its table as a JSON-ready dict and renders it as the lines
``twinrig compare`` prints; :func:`write_json` writes a table for ``--json``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def write_json(path: str | Path, table: Mapping[str, Any]) -> None:
    """Write ``table`` to ``path`` as indented JSON (numpy numbers as floats), with the
    software versions that computed it under ``"versions"``."""
    from models.provenance import software_versions

    doc = {**table, "versions": software_versions()}
    Path(path).write_text(json.dumps(doc, indent=1, default=float))
