"""The checks every configuration's ``validate`` makes of its inputs: one ValueError of one line
that names the key and the allowed range (``walking.horizon must be an integer in [2, 200],
got 1000000000``); no Drake import.

The bounds are physical (a sampling period of a few ms to 1 s, a CoM height under 3 m) or
budgets on time and memory (a horizon, a grid's nodes, a TSDF's voxels): an input past them
is refused before anything is built or allocated.
"""

from __future__ import annotations

import math

# Budgets of one run (time and memory)
MAX_DURATION = 4 * 3600.0  # s simulated
MAX_LOG_SAMPLES = 10_000_000  # duration / control_period: the loggers' rows
MAX_LIST = 1000  # items of a scenario list (objects, posters, obstacles, pushes, commands...)
MAX_VOXELS = 100_000_000  # a TSDF's voxels (8 bytes each: tsdf and weight, float32)
MAX_CELLS = 20_000_000  # the nodes of a grid (the planner's field, a height map)
MAX_COORDINATE = 1000.0  # m, |x|, |y| of a position in the world


def _fmt(x) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if isinstance(x, float) and abs(x - math.pi) < 1e-12:
        return "pi"
    if isinstance(x, float) and abs(x - math.pi / 2) < 1e-12:
        return "pi/2"
    return f"{x:g}" if isinstance(x, float) else str(x)


def interval(lo, hi, lo_open: bool = False, hi_open: bool = False) -> str:
    """``[lo, hi]``, ``(lo, hi]``... (open at an infinite end)."""
    lo_open = lo_open or (isinstance(lo, float) and math.isinf(lo))
    hi_open = hi_open or (isinstance(hi, float) and math.isinf(hi))
    return f"{'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(label: str, v, lo=-math.inf, hi=math.inf, *, lo_open: bool = False,
           hi_open: bool = False, unit: str = "", inf_ok: bool = False) -> float:
    """``v`` if it is a finite number within the interval (``inf_ok``: +inf too), else
    ValueError naming ``label`` and the interval."""
    ok = is_number(v) and not math.isnan(v)
    if ok and math.isinf(v):
        ok = inf_ok and v > 0
    elif ok:
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        what = "a number" + (" or .inf" if inf_ok else "")
        rng = interval(lo, hi, lo_open, hi_open)
        raise ValueError(f"{label} must be {what} in {rng}{' ' + unit if unit else ''}, "
                         f"got {v!r}")
    return v


def positive(label: str, v, hi=math.inf, *, unit: str = "", hi_open: bool = False) -> float:
    return number(label, v, 0.0, hi, lo_open=True, hi_open=hi_open, unit=unit)


def nonnegative(label: str, v, hi=math.inf, *, unit: str = "") -> float:
    return number(label, v, 0.0, hi, unit=unit)


def integer(label: str, v, lo, hi, *, unit: str = "") -> int:
    """``v`` if it is an integer (not a bool) within [lo, hi]."""
    if not (isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi):
        raise ValueError(f"{label} must be an integer in [{lo}, {hi}]"
                         f"{' ' + unit if unit else ''}, got {v!r}")
    return v


def numbers(label: str, v, n: int | None = None, lo=-math.inf, hi=math.inf, *,
            lo_open: bool = False, hi_open: bool = False, unit: str = "",
            what: str = "", min_len: int = 0, max_len: int = MAX_LIST) -> list:
    """``v`` if it is a list of ``n`` (or min_len..max_len) finite numbers within the
    interval."""
    count = (f"{n}" if n is not None else f"{min_len} to {max_len}")
    rng = interval(lo, hi, lo_open, hi_open)
    desc = (f"{label} must be {count} finite numbers{' (' + what + ')' if what else ''} in "
            f"{rng}{' ' + unit if unit else ''}")
    if not isinstance(v, (list, tuple)) or (len(v) != n if n is not None
                                            else not min_len <= len(v) <= max_len):
        raise ValueError(f"{desc}, got {v!r}")
    for x in v:
        try:
            number(label, x, lo, hi, lo_open=lo_open, hi_open=hi_open)
        except ValueError:
            raise ValueError(f"{desc}, got {v!r}") from None
    return v


def choice(label: str, v, options) -> str:
    if not (isinstance(v, str) and v in options):
        raise ValueError(f"{label} must be one of {', '.join(map(str, options))}, got {v!r}")
    return v


def boolean(label: str, v) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{label} must be true or false, got {v!r}")
    return v


def length(label: str, items, hi: int = MAX_LIST) -> None:
    if len(items) > hi:
        raise ValueError(f"{label} must have at most {hi} items, got {len(items)}")
