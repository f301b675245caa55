"""Parameter dataclasses built from keyword arguments; an unknown name is a clear error."""

from __future__ import annotations

import dataclasses
from typing import TypeVar

from .exceptions import InvalidParameterError

P = TypeVar("P")


def build_params(cls: type[P], what: str, **params: object) -> P:
    """``cls(**params)``, or InvalidParameterError naming the unknown keys and the known."""
    known = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise InvalidParameterError(
            f"unknown {what} parameter {', '.join(map(repr, unknown))}; "
            f"{cls.__name__} has {', '.join(known)}"
        )
    return cls(**params)
