"""Reading a config from YAML and reporting every problem in one message.

Each problem is one line, ``  field.path = value: what is allowed``, where what is allowed is
pydantic's own wording with its constraint (``Input should be greater than or equal to 0``,
from the error's ``ge``/``gt``/``le``/``lt`` context), the allowed values of a choice, or the
message of the model's own check::

    'my_scenario.yaml': invalid scenario
      vision.latency_jitter_s = -0.01: Input should be greater than or equal to 0
      camera.widht_px = 3: unknown field
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A config that cannot be used; the message names the source and, for each problem, the
    field, the value given and what is allowed."""


def _allowed(e: Any) -> str:
    """What one pydantic error says is allowed, in the project's words where they say more."""
    value = e.get("input")
    ctx = e.get("ctx", {})
    if e["type"] == "extra_forbidden":
        return "unknown field"
    if e["type"] == "literal_error" and "expected" in ctx:
        return f"allowed values: {ctx['expected']}"
    if e["type"] == "finite_number" or (
        # A bound compared with NaN reads oddly; a model's own check says what it needs.
        isinstance(value, float) and not math.isfinite(value) and e["type"] != "value_error"
    ):
        return "must be a finite number"
    msg: str = e["msg"]
    # A model's own check (a ValueError in a validator): its message is the explanation.
    return msg.removeprefix("Value error, ")


def describe_errors(err: ValidationError) -> list[str]:
    """One line per problem: ``  field.path = value: what is allowed``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        shown = "(missing)" if e["type"] == "missing" else repr(e.get("input"))
        lines.append(f"  {loc} = {shown}: {_allowed(e)}")
    return lines


def validate_model(
    model_cls: type[M],
    data: Any,
    source: str,
    *,
    kind: str = "config",
    error: type[ConfigError] = ConfigError,
) -> M:
    """``model_cls`` validated from a mapping; ``error`` (a :class:`ConfigError`) naming
    ``source`` and every problem otherwise. ``kind`` names what the mapping is (``scenario``,
    ``cell file``) in the message."""
    if not isinstance(data, dict):
        raise error(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return model_cls.model_validate(data)
    except ValidationError as err:
        raise error("\n".join([f"{source}: invalid {kind}", *describe_errors(err)])) from None


def load_yaml_model(
    model_cls: type[M],
    path_or_text: Path | str,
    source: str | None = None,
    *,
    kind: str = "config",
    error: type[ConfigError] = ConfigError,
    prepare: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> M:
    """``model_cls`` from a YAML file (a :class:`~pathlib.Path`) or YAML text (a ``str``).

    Args:
        model_cls: The config model to validate against.
        path_or_text: The file to read, or the YAML itself.
        source: How the message names the input (default: the path, or ``<text>``).
        kind: What the input is, for the message (``scenario``, ``cell file``).
        error: The :class:`ConfigError` subclass raised on any problem (unreadable file,
            invalid YAML, not a mapping, invalid values).
        prepare: Applied to the mapping before validation (e.g. making relative paths in it
            absolute from the file's folder).
    """
    if isinstance(path_or_text, Path):
        source = str(path_or_text) if source is None else source
        try:
            text = path_or_text.read_text()
        except OSError as err:
            raise error(f"{source}: cannot read: {err}") from None
    else:
        source = "<text>" if source is None else source
        text = path_or_text
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise error(f"{source}: not valid YAML: {err}") from None
    if prepare is not None and isinstance(data, dict):
        data = prepare(data)
    return validate_model(model_cls, data, source, kind=kind, error=error)
