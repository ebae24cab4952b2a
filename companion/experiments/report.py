"""The experiments' report writer: every bench leaves ``results.json`` and a human-readable table in its run folder.

Rule 6 of :mod:`companion.experiments`: README figures come from these files. :func:`write_results` writes the
summary as strict JSON (:func:`companion.reports.report.json_safe`: a non-finite number becomes ``null``, so any
JSON reader can load it, tuples become lists, numpy scalars plain numbers, anything else its ``str``) and the table
next to it; the plots are each bench's own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from companion.reports.report import json_safe

RESULTS_JSON = "results.json"


def write_results(
    folder: Path, data: Any, table: str, *, table_name: str = "results.md", indent: int = 2
) -> list[Path]:
    """``folder/results.json`` (``data``) and ``folder/<table_name>`` (``table``); returns both paths."""
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / RESULTS_JSON, folder / table_name]
    files[0].write_text(json.dumps(json_safe(data), indent=indent, allow_nan=False))
    files[1].write_text(table)
    return files


__all__ = ["RESULTS_JSON", "write_results"]
