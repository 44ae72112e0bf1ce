"""Encoding of solver checkpoints as strict JSON (:meth:`CulturalAlgorithm.state_dict`).

``+inf`` costs are stored as ``null``; the random generator's ``bit_generator.state`` is stored
with its arrays as ``{"__ndarray__": [...], "dtype": ...}``, so a solver rebuilt from a
checkpoint continues bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ca_tuner.errors import TunerError

__all__ = ['STATE_VERSION', 'dec', 'enc', 'rng_from_state', 'rng_state']

#: Version tag of :meth:`CulturalAlgorithm.state_dict` checkpoints.
STATE_VERSION = 1


def enc(value: float) -> float | None:
    """Float for JSON: non-finite as None (only ever +inf here)."""
    value = float(value)
    return value if math.isfinite(value) else None


def dec(value: float | None) -> float:
    """Inverse of :func:`enc`: None as +inf."""
    return math.inf if value is None else float(value)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return {'__ndarray__': obj.tolist(), 'dtype': str(obj.dtype)}
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _unjsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        if '__ndarray__' in obj:
            return np.asarray(obj['__ndarray__'], dtype=obj['dtype'])
        return {k: _unjsonable(v) for k, v in obj.items()}
    return obj


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The generator's state as JSON-safe data."""
    return _jsonable(rng.bit_generator.state)  # type: ignore[no-any-return]


def rng_from_state(state: Mapping[str, Any]) -> np.random.Generator:
    """A generator in the state :func:`rng_state` stored."""
    state = _unjsonable(dict(state))
    name = state.get('bit_generator')
    bitgen_cls = getattr(np.random, str(name), None)
    if bitgen_cls is None or not isinstance(bitgen_cls, type) or not issubclass(
            bitgen_cls, np.random.BitGenerator):
        msg = f'unknown bit generator {name!r} in checkpoint'
        raise TunerError(msg)
    bitgen = bitgen_cls()
    bitgen.state = state
    return np.random.Generator(bitgen)
