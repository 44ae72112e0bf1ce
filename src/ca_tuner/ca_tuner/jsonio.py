"""JSON and file-writing helpers shared by the tuner's tools (one convention, one place).

Numbers in our JSON files: finite floats as they are; NaN as ``null``; +-inf as the strings
``'inf'`` / ``'-inf'`` (``float()`` reads them back), or as ``null`` where a file's format says
so (``tune_offline``'s). Files are written atomically: a temporary file in the same folder,
fsynced, then ``os.replace``, so a reader never sees half a file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, SupportsFloat

import numpy as np


def json_value(x: SupportsFloat) -> float | str | None:
    """A float for strict JSON: finite as is, NaN as ``None`` and +-inf as ``'inf'``/``'-inf'``.

    ``float()`` turns the strings back into infinities.
    """
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return 'inf' if x > 0 else '-inf'
    return x


def json_safe(obj: Any, *, keep_inf: bool = True) -> Any:
    """A strict-JSON copy of ``obj``: numpy scalars and arrays as plain values, floats by
    :func:`json_value` (with ``keep_inf=False`` an infinity becomes ``None`` too)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v, keep_inf=keep_inf) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, keep_inf=keep_inf) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist(), keep_inf=keep_inf)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return json_value(obj) if keep_inf or math.isfinite(obj) or math.isnan(obj) else None
    return obj


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and ``os.replace`` (atomic)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json_atomic(path: Path, obj: Any, indent: int | None = 1) -> None:
    """Write ``obj`` (already strict-JSON-safe) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(obj, indent=indent, allow_nan=False) + '\n')
