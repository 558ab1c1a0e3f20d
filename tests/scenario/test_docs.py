"""docs/scenarios.md is generated from the schema and must be current."""

from pathlib import Path

from vfal.scenario.docs import render_markdown
from vfal.scenario.schema import Scenario

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"


def test_docs_are_current() -> None:
    # Regenerate with: python -m vfal.scenario.docs > docs/scenarios.md
    assert DOC.read_text() == render_markdown()


def test_every_leaf_field_is_described() -> None:
    def walk(model: type, prefix: str = "") -> list[str]:
        missing = []
        for name, info in model.model_fields.items():
            ann = info.annotation
            if isinstance(ann, type) and hasattr(ann, "model_fields") and ann.__name__ != "Range":
                missing += walk(ann, prefix + name + ".")
            elif not info.description:
                missing.append(prefix + name)
        return missing

    assert walk(Scenario) == []
