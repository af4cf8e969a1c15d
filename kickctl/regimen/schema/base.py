"""What every model of the regimen schema shares: the strict, frozen pydantic base and the validators of a
registered name and of a practical bound."""

from __future__ import annotations

from typing import Mapping

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict
from pydantic_core import PydanticCustomError


class _Model(BaseModel):
    # a field's docstring is its description, in the JSON Schema editors read (kickctl schema)
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


def _registered(registry: Mapping[str, object], first: str | None = None) -> BeforeValidator:
    """A field validator admitting exactly the names of ``registry`` (read when a regimen is validated).

    A bad value fails as a ``Literal`` of those names would, ``first`` (if
    given) listed before the others: "expected 'rolling' or 'stand'".
    """

    def check(value):
        if isinstance(value, str) and value in registry:
            return value
        names = [repr(n) for n in ([first] if first else []) + [n for n in registry if n != first]]
        expected = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
        raise PydanticCustomError("literal_error", "Input should be {expected}", {"expected": expected})

    return BeforeValidator(check)


def _at_most(limit: int, why: str):
    """A validator bounding a setting whose larger values make a run impractical, saying why."""
    def check(v):
        if v is not None and v > limit:
            raise ValueError(f"must be <= {limit} (got {v}): {why}")
        return v

    return AfterValidator(check)
