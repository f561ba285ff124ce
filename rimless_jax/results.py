"""The one JSON encoder of the package: typed results, arrays and statuses to strict JSON.

Every JSON the package writes (CLI ``--json``, ``reproduce`` records, the ROA study) goes
through :func:`to_jsonable`, by one rule:

* an ``eqx.Module`` or dataclass → an object of its fields (a ``report()`` method, where a result
  defines one, gives the curated view instead);
* a :class:`~rimless_jax.status.LevelStatus`-like string enumeration → its value, an
  integer enumeration (``Status``) → its lower-case name;
* numpy/JAX arrays and scalars → lists and numbers; NaN and ±inf → ``null`` (strict JSON);
* dict keys that start with ``_`` hold in-memory objects (designs, raw samples) and are left out.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

import numpy as np


def to_jsonable(x: Any) -> Any:
    """``x`` as plain Python data that ``json.dumps(..., allow_nan=False)`` accepts (see module)."""
    if isinstance(x, enum.Enum):
        return x.value if isinstance(x.value, str) else x.name.lower()
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if hasattr(x, "report") and callable(x.report):
        return to_jsonable(x.report())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_jsonable(getattr(x, f.name)) for f in dataclasses.fields(x) if not f.name.startswith("_")}
    if isinstance(x, (str, bytes)) or x is None or isinstance(x, bool):
        return x
    if hasattr(x, "__array__"):
        a = np.asarray(x)
        if a.dtype.kind == "c":
            return to_jsonable(np.stack([a.real, a.imag], axis=-1))
        return to_jsonable(a.tolist()) if a.ndim else to_jsonable(a.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def fields_dict(obj: Any) -> dict:
    """The fields of a dataclass or ``eqx.Module`` result as a dict, in declaration order (not encoded)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def dumps(obj: Any, **kwargs) -> str:
    """Strict JSON text of :func:`to_jsonable` (``obj``); ``kwargs`` go to ``json.dumps``."""
    return json.dumps(to_jsonable(obj), allow_nan=False, **kwargs)


__all__ = ["dumps", "fields_dict", "to_jsonable"]
