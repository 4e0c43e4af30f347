"""Compact JSON with float32-precision numbers (shortest decimal that round-trips to the same float32)."""

import json

import numpy as np


def _f32(x) -> str:
    v = np.float32(x)
    if not np.isfinite(v):
        raise ValueError("non-finite number in JSON output")
    if v == 0 or 1e-4 <= abs(v) < 1e7:
        return np.format_float_positional(v, unique=True, trim="-")
    return np.format_float_scientific(v, unique=True, trim="-")


def _encode(o, out: list):
    if isinstance(o, dict):
        out.append("{")
        for i, (k, v) in enumerate(o.items()):
            if i:
                out.append(",")
            out.append(json.dumps(k) + ":")
            _encode(v, out)
        out.append("}")
    elif isinstance(o, (list, tuple)):
        out.append("[")
        for i, v in enumerate(o):
            if i:
                out.append(",")
            _encode(v, out)
        out.append("]")
    elif isinstance(o, bool) or o is None or isinstance(o, (str, int, np.integer)):
        out.append(json.dumps(int(o) if isinstance(o, np.integer) else o))
    else:
        out.append(_f32(o))


def dumps_f32(o) -> str:
    out: list[str] = []
    _encode(o, out)
    return "".join(out)
