"""The project as an installed package: pyproject.toml lists every package of the source
(setuptools installs only the listed ones, so a package left out works from a checkout and
an editable install, and is missing from a wheel), and ships every YAML file of conf/."""

from __future__ import annotations

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11 and later

ROOT = Path(__file__).resolve().parents[1]
SETUP = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_of_the_source_is_listed():
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("solver", "pipeline")
        for p in (ROOT / top).rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    listed = set(SETUP["packages"])
    assert found - listed == set(), f"packages left out of pyproject.toml: {found - listed}"
    assert [p for p in listed if not _directory(p).is_dir()] == []


def _directory(package: str) -> Path:
    """Where setuptools finds ``package``: under the nearest mapped parent of package-dir."""
    parts = package.split(".")
    for n in range(len(parts), 0, -1):
        if (mapped := SETUP["package-dir"].get(".".join(parts[:n]))) is not None:
            return ROOT.joinpath(mapped, *parts[n:])
    return ROOT.joinpath(*parts)


def test_every_yaml_of_conf_is_shipped_with_the_configuration():
    conf = ROOT / SETUP["package-dir"]["pipeline.conf"]
    patterns = SETUP["package-data"]["pipeline.conf"]
    shipped = {p for pattern in patterns for p in conf.glob(pattern)}
    assert set(conf.rglob("*.yaml")) == shipped
