"""Two helpers of the per-sample code that the drivers and the controllers share.

* :func:`all_finite`: the finite check of a set of floats, with one sum. A sum of floats is NaN or
  infinite when one of them is, and finite values make it infinite only by overflowing it; so one
  ``math.isfinite(sum(values))`` checks a whole sample, and only a sum that is not finite has its values
  looked at one by one. (``rdja_msgs_py``, the layer below this package, checks message fields alike.)
* :func:`frozen_instance`: a frozen dataclass built without its generated ``__init__``'s
  ``object.__setattr__`` per field, which costs most of a small estimate or sample at 1 kHz.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import isfinite
from typing import Any

__all__ = ["all_finite", "frozen_instance"]


def all_finite(values: Sequence[float]) -> bool:
    """Whether every one of ``values`` (floats) is finite (one sum; the values one by one only when the
    sum is not finite)."""
    return isfinite(sum(values)) or all(map(isfinite, values))


def frozen_instance[T](cls: type[T], fields: dict[str, Any]) -> T:
    """An instance of the frozen dataclass ``cls`` whose fields are ``fields`` (every one, in order).

    The same object as ``cls(**fields)`` (equal, hashed and printed alike, still frozen), made without the
    generated ``__init__``'s ``object.__setattr__`` per field. For dataclasses without ``__post_init__``
    and without slots only.
    """
    obj = object.__new__(cls)
    object.__setattr__(obj, "__dict__", fields)
    return obj
