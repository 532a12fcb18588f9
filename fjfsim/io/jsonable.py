"""Turning results into what JSON can hold."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def json_ready(value):
    """A JSON-ready copy: mappings and sequences recursively, NumPy scalars and arrays to Python, non-finite floats to None.

    results.json never holds NaN or inf: a value that is not a number is written as null.
    """
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_ready(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
