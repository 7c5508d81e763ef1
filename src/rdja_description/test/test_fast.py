"""The per-sample helpers: the one-sum finite check and the frozen dataclass made without setattr."""

from __future__ import annotations

import dataclasses
import math

import pytest

from rdja_description.fast import all_finite, frozen_instance


@pytest.mark.parametrize(("values", "finite"), [
    ((), True),
    ((0.0, -1.5, 2e300), True),
    ((1e308, 1e308), True),                   # finite values whose sum overflows: looked at one by one
    ((-1e308, -1e308, 1.0), True),
    ((1.0, math.nan), False),
    ((math.inf, -math.inf), False),           # their sum is NaN
    ((1e308, 1e308, math.inf), False),
    ((math.nan,), False),
])
def test_all_finite_is_every_value_finite(values: tuple[float, ...], finite: bool) -> None:
    assert all_finite(values) is finite
    assert all_finite(list(values)) is finite
    assert finite == all(math.isfinite(x) for x in values)


@dataclasses.dataclass(frozen=True)
class _Estimate:
    stamp_ns: int
    q: float
    hit: tuple[str, ...] = ()


def test_frozen_instance_is_the_constructed_object() -> None:
    built = frozen_instance(_Estimate, {"stamp_ns": 7, "q": 0.25, "hit": ("torque",)})
    ref = _Estimate(7, 0.25, ("torque",))
    assert built == ref and hash(built) == hash(ref) and repr(built) == repr(ref)
    assert dataclasses.asdict(built) == dataclasses.asdict(ref)
    with pytest.raises(dataclasses.FrozenInstanceError):
        built.q = 1.0  # type: ignore[misc]
