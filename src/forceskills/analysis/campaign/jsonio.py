"""Strict JSON for everything a campaign writes: plain types, non-finite floats as ``null``.

``json.dump`` writes ``NaN``/``Infinity`` by default, which no strict JSON
parser reads; every campaign file goes through :func:`jsonable` and is then
dumped with ``allow_nan=False``, so a non-finite value that slipped past the
conversion is an error here, never an invalid file.
"""

from __future__ import annotations

import enum
import gzip
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from forceskills.analysis.campaign.paths import is_gzipped_name


def jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays converted, non-finite floats to ``None``."""
    if isinstance(obj, enum.Enum):
        return jsonable(obj.value)
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    return str(obj)  # Path and anything else: its text


def dumps_strict(obj: Any, indent: int | None = 1) -> str:
    """``obj`` as strict JSON text (after :func:`jsonable`)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write strict JSON to a temp file beside ``path`` and rename it over ``path``; gzipped when the
    name ends in ``.gz``, as :func:`~forceskills.analysis.campaign.report.load_report` reads it (no
    time stamp in the gzip header: the same report, the same bytes)."""
    path = Path(path)
    data = (dumps_strict(obj) + "\n").encode()  # fails before the file is touched
    if is_gzipped_name(path):
        data = gzip.compress(data, mtime=0)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=str(path.parent))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
