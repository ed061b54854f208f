"""Writing values into CSV cells, the same way in every CSV survive writes (training logs, comparisons)."""

from __future__ import annotations

import math
from typing import Any


def csv_cell(value: Any) -> Any:
    """One CSV cell: empty for None, NaN and infinities (a CSV reader sees a missing value), floats in
    6 significant digits, booleans as 0 or 1, anything else as it is."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return int(value)
    return f"{value:.6g}" if isinstance(value, float) else value
