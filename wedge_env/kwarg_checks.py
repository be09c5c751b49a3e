"""Checks of the env kwargs: numbers, ints, choices, the ``randomize`` ranges and the field
keywords next to an explicit ``params``; each raises ``ValueError`` naming the culprit.

Used by :func:`wedge_env.task.make_config` (which re-exports these names).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from .params import WedgeClutchParams


def _real(value: Any) -> bool:
    """A real number (numpy scalars included), not a bool."""
    return not isinstance(value, bool | np.bool_) and isinstance(value, numbers.Real)


def _positive(name: str, value: Any) -> float:
    if not _real(value) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return float(value)


def _nonnegative(name: str, value: Any) -> float:
    if not _real(value) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return float(value)


def _counts(name: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be a positive int or None, got {value!r}")
    if not 1 <= value <= 2**31:
        raise ValueError(f"{name} must be in [1, 2**31], got {value!r}")
    return int(value)


def _int_in(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an int, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return int(value)


def _unit(name: str, value: Any) -> float:
    if not _real(value) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


def _randomize(base: WedgeClutchParams, spec: Any) -> tuple[tuple[str, float, float], ...]:
    if spec is None:
        return ()
    if not isinstance(spec, Mapping):
        raise ValueError(f"randomize must be a dict field -> (lo, hi) or None, got {spec!r}")
    fields = WedgeClutchParams.field_names()
    out = []
    for name, rng in spec.items():
        if name not in fields:
            raise ValueError(f"randomize: unknown WedgeClutchParams field {name!r}")
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"randomize[{name!r}] must be a pair (lo, hi), got {rng!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"randomize[{name!r}] must be finite with lo <= hi, got {rng!r}")
        out.append((name, lo, hi))
    for corner in ("lo", "hi"):
        draws = {n: (lo if corner == "lo" else hi) for n, lo, hi in out}
        try:
            base.replace(**draws)
        except ValueError as exc:
            raise ValueError(
                f"randomize range gives invalid parameters at its {corner}: {exc}"
            ) from exc
    return tuple(out)


def _explicit_params(base: WedgeClutchParams, overrides: dict, randomize: Any) -> dict:
    """The field keywords (an id's registered ones or given) next to an explicit ``params``: each
    must agree with it (else ValueError naming both values); a randomized field's keyword is
    dropped (drawn per episode) and ``params`` must hold a value in its range."""
    fields = WedgeClutchParams.field_names()
    drawn = (
        {k: v for k, v in randomize.items() if k in fields}
        if isinstance(randomize, Mapping)
        else {}
    )
    for name, value in overrides.items():
        if name in drawn:
            continue
        mine = getattr(base, name)
        if getattr(base.replace(**{name: value}), name) != mine:
            raise ValueError(
                f"params.{name} = {mine!r} conflicts with {name} = {value!r} (the env id's "
                f"registered value or a keyword): give {name}={mine!r} as well to run at it"
            )
    for name, rng in drawn.items():
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            continue  # _randomize names the bad range
        mine = getattr(base, name)
        if not lo <= mine <= hi:
            raise ValueError(
                f"params.{name} = {mine!r} lies outside randomize[{name!r}] = [{lo:g}, {hi:g}], "
                f"drawn per episode: give randomize=None (or a range holding it) to run at it"
            )
    return {k: v for k, v in overrides.items() if k not in drawn}
