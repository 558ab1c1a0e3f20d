"""The base class of every configuration of the project: scenarios, controller, safety layer,
drivers and cell files.

A config is frozen (a value read once at load is the value for the whole run), rejects unknown
fields (a misspelt key is an error, not a silent default), rejects inf and NaN (a bound that
is not a number would pass every comparison against it or none), validates its defaults as it
validates input, and takes each field's description from the docstring under it (the
scenario reference, docs/scenarios.md, is generated from them).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """Frozen, closed, finite, validated: the common configuration of every config model."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        validate_default=True,
        use_attribute_docstrings=True,
    )
