"""Small helpers shared by the subcommands: parsing number lists, printing JSON."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np

from armplan.errors import InputError


def parse_floats(text: str, what: str, n: int | None = None) -> np.ndarray:
    """Parse ``"1,2,3"`` into floats; InputError naming ``what`` on a bad value."""
    parts = [p.strip() for p in str(text).replace(" ", ",").split(",") if p.strip()]
    vals = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise InputError(f"'{p}' is not a number", source="<command line>", path=what) from None
        if not math.isfinite(v):
            raise InputError(f"'{p}' is not a finite number", source="<command line>",
                             path=what) from None
        vals.append(v)
    if n is not None and len(vals) != n:
        raise InputError(f"expected {n} numbers, got {len(vals)}", source="<command line>",
                         path=what)
    return np.array(vals, dtype=float)


def seed_arg(text: str) -> int:
    """argparse type of a seed: a whole number in [0, 2**32) (numpy's generators refuse
    negative seeds)."""
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"expected a seed from 0 to 4294967295, got {v}")
    return v


def finite_arg(text: str) -> float:
    """argparse type of a finite number (nan and inf refused)."""
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return v


def to_jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    return x


def print_json(obj: Any) -> None:
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def add_robot_arg(p) -> None:
    p.add_argument("--robot", default=None, metavar="FILE",
                   help="robot description YAML (default: the bundled 'humanoid')")


HEAP_TOP_PAD = 64 << 20
"""bytes: what glibc's malloc keeps at the top of the heap for a batch command (M_TOP_PAD)."""


def keep_heap_for_batches(pad: int = HEAP_TOP_PAD) -> bool:
    """Ask the C library's malloc to keep ``pad`` bytes at the top of the heap when it grows
    and when memory is freed (glibc's M_TOP_PAD, default 128 KiB), for the rest of this
    process. A batch of numpy work frees and allocates arrays of 0.1-3 MB hundreds of times;
    by default each comes back as fresh pages from the kernel: hundreds to ~2,000 page faults per
    5,000-target IK solve, about a sixth of its CPU time (measured: 33.6 -> 27.8 ms). Memory in
    use is the same; up to ``pad`` freed bytes stay with the process until it exits. Returns
    False (and changes nothing) where the C library has no mallopt (not glibc)."""
    import ctypes  # here: only batch commands need it (numpy has imported it already)

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return bool(mallopt(-2, int(pad)))  # -2: M_TOP_PAD
