"""The one config base and loader: what a config refuses, and what a refusal says."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from pydantic import Field, ValidationError

from vfal.config import ConfigError, StrictModel, load_yaml_model, validate_model

SRC = Path(__file__).resolve().parents[2] / "src" / "vfal"


class Inner(StrictModel):
    gain: float = Field(1.0, gt=0.0, le=10.0)
    """A gain (0, 10] [-]."""


class Outer(StrictModel):
    name: str
    mode: str = Field("a", pattern="^[ab]$")
    inner: Inner = Inner()
    period_s: float = Field(0.008, ge=0.001)


def test_every_config_model_derives_from_the_one_base() -> None:
    # Any pydantic model in the package: a class naming BaseModel as its base, outside the base.
    direct = [
        f"{f.relative_to(SRC)}: {node.name}"
        for f in sorted(SRC.rglob("*.py"))
        if f.relative_to(SRC).as_posix() != "config/base.py"
        for node in ast.walk(ast.parse(f.read_text()))
        if isinstance(node, ast.ClassDef)
        and any(ast.unparse(b).split(".")[-1] == "BaseModel" for b in node.bases)
    ]
    assert direct == []


def test_inf_nan_extra_fields_and_assignment_are_refused() -> None:
    for bad in (float("inf"), float("-inf"), float("nan")):
        with pytest.raises(ValidationError, match="finite number"):
            Outer(name="x", period_s=bad)
    with pytest.raises(ValidationError, match="Extra inputs"):
        Outer.model_validate({"name": "x", "perod_s": 0.01})
    cfg = Outer(name="x")
    with pytest.raises(ValidationError, match="frozen"):
        cfg.period_s = 0.01  # type: ignore[misc]


def test_defaults_are_validated_and_docstrings_become_descriptions() -> None:
    class BadDefault(StrictModel):
        rate_hz: float = Field(-1.0, gt=0.0)

    with pytest.raises(ValidationError, match="greater than 0"):
        BadDefault()
    assert Inner.model_fields["gain"].description == "A gain (0, 10] [-]."


def test_each_problem_names_field_value_and_constraint() -> None:
    text = "name: x\nmode: c\ninner: {gain: 12, gian: 1}\nperiod_s: .nan\n"
    with pytest.raises(ConfigError) as e:
        load_yaml_model(Outer, text, "cell.yaml", kind="test file")
    lines = str(e.value).splitlines()
    assert lines[0] == "cell.yaml: invalid test file"
    assert sorted(lines[1:]) == [
        "  inner.gain = 12: Input should be less than or equal to 10",
        "  inner.gian = 1: unknown field",
        "  mode = 'c': String should match pattern '^[ab]$'",
        "  period_s = nan: must be a finite number",
    ]
    with pytest.raises(ConfigError, match=r"^<dict>: invalid config\n  name = \(missing\)"):
        validate_model(Outer, {}, "<dict>")


def test_a_models_own_check_keeps_its_message() -> None:
    class Ordered(StrictModel):
        low: float
        high: float

        def model_post_init(self, _: object) -> None:
            if self.low > self.high:
                raise ValueError(f"low {self.low} must be <= high {self.high}")

    with pytest.raises(ConfigError, match=r"\(top level\) = .*: low 2.0 must be <= high 1.0$"):
        validate_model(Ordered, {"low": 2.0, "high": 1.0}, "r.yaml")


def test_files_text_and_what_is_not_a_config(tmp_path: Path) -> None:
    class FileError(ConfigError):
        pass

    f = tmp_path / "c.yaml"
    f.write_text("name: from-file\n")
    assert load_yaml_model(Outer, f).name == "from-file"
    assert load_yaml_model(Outer, "name: from-text").name == "from-text"
    with pytest.raises(FileError, match=r"missing\.yaml: cannot read"):
        load_yaml_model(Outer, tmp_path / "missing.yaml", error=FileError)
    with pytest.raises(FileError, match=r"^<text>: not valid YAML"):
        load_yaml_model(Outer, "name: [unclosed", error=FileError)
    with pytest.raises(FileError, match=r"^s: expected a mapping at the top level, got list"):
        load_yaml_model(Outer, "- a\n", "s", error=FileError)
    upper = load_yaml_model(Outer, "name: x", prepare=lambda d: d | {"name": d["name"].upper()})
    assert upper.name == "X"
