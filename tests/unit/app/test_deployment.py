"""No Docker engine runs here: keep the compose file and README honest another way."""

from __future__ import annotations

import re
from pathlib import Path

from app.settings import Settings

ROOT = Path(__file__).resolve().parents[3]


def _compose_vars() -> set[str]:
    return set(
        re.findall(r"^\s+(WMPLAN_[A-Z0-9_]+):", (ROOT / "docker-compose.yml").read_text(), re.M)
    )


def test_every_compose_variable_is_a_real_setting() -> None:
    fields = {f"WMPLAN_{name.upper()}" for name in Settings.model_fields}
    found = _compose_vars()
    assert found, "compose file sets no WMPLAN_ variables?"
    assert found <= fields, found - fields


def test_readme_settings_section_names_what_compose_sets() -> None:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Settings", 1)[1].split("\n## ", 1)[0]
    assert _compose_vars() <= set(re.findall(r"WMPLAN_[A-Z0-9_]+", section))
    fields = {f"WMPLAN_{name.upper()}" for name in Settings.model_fields}
    assert set(re.findall(r"WMPLAN_[A-Z0-9_]+", readme)) <= fields


def test_dockerfile_runs_as_non_root_with_a_healthcheck() -> None:
    df = (ROOT / "Dockerfile").read_text()
    assert "USER wmplan" in df and "HEALTHCHECK" in df and "whl/cpu" in df
