"""Where a cube is: the one test of a path here or a URL elsewhere (pipeline/location.py)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline import store
from pipeline.location import is_local, normalize

pytestmark = pytest.mark.kernel_free  # no kernel to wait for (conftest)


@pytest.mark.parametrize(
    "url, local",
    [
        ("/data/c.zarr", True),
        ("results/c.zarr", True),
        ("~/c.zarr", True),
        ("file:///data/c.zarr", True),
        ("s3://bucket/c.zarr", False),
        ("memory://c.zarr", False),
    ],
)
def test_a_path_or_a_file_url_is_local_and_any_other_url_is_not(url, local):
    assert is_local(url) is local
    assert is_local(normalize(url)) is local  # normalizing keeps the side


def test_normalize_gives_an_absolute_plain_path_here_and_passes_other_urls():
    assert normalize("file:///data/c.zarr") == "/data/c.zarr"
    assert normalize("results/c.zarr") == os.path.join(os.getcwd(), "results", "c.zarr")
    assert normalize("~/c.zarr") == os.path.join(os.path.expanduser("~"), "c.zarr")
    assert normalize("s3://bucket/c.zarr") == "s3://bucket/c.zarr"


def test_a_report_goes_beside_a_local_store_whatever_its_spelling(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    beside = Path("/data/c-report")
    assert store.report_dir_for("/data/c.zarr") == beside
    assert store.report_dir_for("file:///data/c.zarr") == beside  # was the working directory
    assert store.report_dir_for("s3://bucket/c.zarr") == tmp_path / "c-report"
