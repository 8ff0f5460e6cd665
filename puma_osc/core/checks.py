"""The package's input checks: finite numbers, shapes and ranges.

Pure (numpy only). Every check either returns the value in its canonical type or raises one of
the package's errors (``puma_osc.core.errors``) with a message that says which input was wrong,
what it was and what is expected, e.g. ``q: expected 6 values [rad], got shape (5,)``.
``error`` picks the type: InvalidInputError (the default) for a value that arrives at run time
(a joint state, a goal, a message), ConfigError for a gain, a limit or a parameter.

Who uses them: ``core.params.Param`` (node parameters), ``control.gains`` (the gains'
dataclasses), ``core.opspace`` and the plant (joint vectors), ``core.goals`` and
``core.obstacle_set`` (poses), ``ros.joints`` and ``ros.osc_msgs`` (messages).
"""

import math

import numpy as np

from puma_osc.core.errors import ConfigError, InvalidInputError


def _unit(unit: str) -> str:
    return f' [{unit}]' if unit else ''


def all_finite(values) -> bool:
    """True when every value of a flat sequence is a finite number (cheap for short tuples)."""
    return all(math.isfinite(float(v)) for v in values)


def check_vector(name: str, value, size: int, unit: str = '',
                 error=InvalidInputError) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` values, else ``error``."""
    arr = value if type(value) is np.ndarray and value.dtype == np.float64 else \
        np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise error(f'{name}: expected {size} values{_unit(unit)}, got shape {arr.shape}')
    if not np.isfinite(arr).all():
        raise error(f'{name}: expected finite numbers, got {arr.tolist()}')
    return arr


def check_finite(name: str, arr, error=InvalidInputError) -> np.ndarray:
    """``arr`` (any shape) if every entry is finite, else ``error`` with the values."""
    arr = np.asarray(arr, dtype=float)
    if not np.isfinite(arr).all():
        raise error(f'{name}: expected finite numbers, got {arr.tolist()}')
    return arr


def _relation(low: float, low_inclusive: bool) -> str:
    return f'{">=" if low_inclusive else ">"} {low:g}'


def check_scalar(name: str, value, unit: str, low: float, low_inclusive: bool = False,
                 error=ConfigError) -> float:
    """``value`` as a float that is finite and > ``low`` (>= with ``low_inclusive``)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f'{name}: expected a number [{unit}], got {value!r}') from exc
    if not (math.isfinite(v) and (v >= low if low_inclusive else v > low)):
        raise error(f'{name}: expected a finite number {_relation(low, low_inclusive)} '
                    f'[{unit}], got {value!r}')
    return v


def check_per_axis(name: str, value, unit: str, low: float, low_inclusive: bool,
                   error=ConfigError) -> np.ndarray:
    """``value`` as a float array of shape () or (m,), every entry finite and > ``low`` (>=
    with ``low_inclusive``): a gain given once for all axes or once per axis."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(
            f'{name}: expected a number or one number per axis [{unit}], got {value!r}') from exc
    if arr.ndim > 1 or arr.size == 0:
        raise error(
            f'{name}: expected a number or a 1-D array with one number per axis [{unit}], got '
            f'shape {arr.shape}')
    ok = np.isfinite(arr) & ((arr >= low) if low_inclusive else (arr > low))
    if not ok.all():
        raise error(f'{name}: expected finite numbers {_relation(low, low_inclusive)} '
                    f'[{unit}], got {arr.tolist()}')
    return arr


def range_text(lo=None, hi=None) -> str:
    """' in [lo, hi]', ' >= lo', ' <= hi' or '' (for 'expected a number<range_text>')."""
    if lo is not None and hi is not None:
        return f' in [{lo:g}, {hi:g}]'
    if lo is not None:
        return f' >= {lo:g}'
    if hi is not None:
        return f' <= {hi:g}'
    return ''


def check_number(name: str, value, integer: bool = False, lo=None, hi=None,
                 error=ConfigError):
    """``value`` as an int (``integer``) or a finite float inside the inclusive bounds
    ``lo``..``hi`` (None: unbounded); a bool is not a number, an int is a float (YAML writes 2
    for 2.0)."""
    bounds = range_text(lo, hi)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f'{name}: expected {"an integer" if integer else "a number"}{bounds}, got '
                    f'{value!r}')
    if integer and not isinstance(value, int):
        raise error(f'{name}: expected an integer{bounds}, got {value!r}')
    v = int(value) if integer else float(value)
    if not integer and not math.isfinite(v):
        raise error(f'{name}: expected a finite number{bounds}, got {value!r}')
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise error(f'{name}: expected{bounds}, got {value!r}')
    return v
