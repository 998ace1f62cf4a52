"""A dataclass field that is a ROS parameter: :func:`param`, and :func:`validate` of its values.

:class:`.config.GraspDetectorConfig` declares every parameter with :func:`param`
(its description and range in the field's metadata, from which the nodes declare
their parameters) and checks its values with :func:`validate` on construction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field

__all__ = ["param", "validate"]


def param(
    default, description: str, *, low=None, high=None, choices=None, pattern=None, stage: str = ""
):
    """A config field with its ROS parameter description and range (or choices, or a pattern)."""
    meta = {
        "description": description,
        "low": low,
        "high": high,
        "choices": choices,
        "pattern": pattern,
        "stage": stage,
    }
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


def validate(config) -> None:
    """Raise ValueError/TypeError naming the first field of the dataclass ``config`` whose value
    does not fit its :func:`param` metadata (type of the default, range, choices, pattern); a
    list becomes a tuple of floats, an integral float an int, an int a float where the
    default is one."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        meta = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if isinstance(default, tuple):
            try:
                value = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise TypeError(f"{f.name} must be a list of numbers, got {value!r}") from None
            if not value:
                raise ValueError(f"{f.name} must not be empty")
            object.__setattr__(config, f.name, value)
            items = value
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError(f"{f.name} must be a bool, got {value!r}")
            items = ()
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                    object.__setattr__(config, f.name, value)
                else:
                    raise TypeError(f"{f.name} must be an integer, got {value!r}")
            items = (value,)
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{f.name} must be a number, got {value!r}")
            value = float(value)
            object.__setattr__(config, f.name, value)
            items = (value,)
        else:
            if not isinstance(value, str):
                raise TypeError(f"{f.name} must be a string, got {value!r}")
            if meta.get("choices") and value not in meta["choices"]:
                raise ValueError(f"{f.name} must be one of {meta['choices']}, got {value!r}")
            if meta.get("pattern") is not None and not meta["pattern"].match(value):
                raise ValueError(
                    f"{f.name} must be a detector name (e.g. 'paper') or "
                    f"'package.module:Class', got {value!r}"
                )
            items = ()
        for v in items:
            if v != v:
                raise ValueError(f"{f.name} must not be NaN")
            if meta.get("low") is not None and v < meta["low"]:
                raise ValueError(f"{f.name} must be >= {meta['low']}, got {v!r}")
            if meta.get("high") is not None and v > meta["high"]:
                raise ValueError(f"{f.name} must be <= {meta['high']}, got {v!r}")
