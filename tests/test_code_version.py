"""A cube is resumed only by the code that computed it: the code version recorded in a cube
covers every source file of solver/ and the pipeline's modules that decide what is computed,
and a resume under another version is refused, naming both and the ways on."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["sweep=smoke", "sweep.samples=2", "solver.T=0.5", "cluster=serial", "report=false",
         "progress=false"]  # fmt: skip


@pytest.fixture
def project(tmp_path):
    """A copy of the project's packages, importable ahead of the installed ones."""
    dest = tmp_path / "proj"
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    shutil.copytree(ROOT / "solver", dest / "solver", ignore=ignore)
    shutil.copytree(ROOT / "pipeline", dest / "pipeline", ignore=ignore)
    shutil.copytree(ROOT / "conf", dest / "pipeline" / "conf", ignore=ignore,
                    dirs_exist_ok=True)  # fmt: skip
    return dest


def run(project: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(project)}
    return subprocess.run([sys.executable, "-m", "pipeline", *SMALL, *overrides], cwd=project,
                          env=env, capture_output=True, text=True, timeout=600)  # fmt: skip


def digest(path: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(path)).encode() + p.read_bytes())
    return h.hexdigest()


def versions(stderr: str) -> tuple[str, str]:
    m = re.search(r"computed by code version (.+?); this is code version (.+?), ", stderr)
    assert m, stderr
    return m.group(1), m.group(2)


@pytest.mark.parametrize(
    "edited", ["solver/_api.py", "pipeline/config.py"], ids=lambda p: f"after-an-edit-of-{p}"
)
def test_a_cube_is_not_resumed_by_other_code(project, tmp_path, edited):
    """End to end, for one file of each part (the version's two digests); that every other
    covered file counts is checked below, without a run."""
    store = tmp_path / "cube.zarr"
    first = run(project, f"store={store}")
    assert first.returncode == 0, first.stderr
    before = digest(store)
    source = project / edited
    original = source.read_text()
    source.write_text(original + "\n# one more line\n")

    refused = run(project, f"store={store}")
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "found 9 of 9 blocks done" not in refused.stdout
    old, new = versions(refused.stderr)
    assert old != new
    assert "overwrite=true" in refused.stderr and "another store" in refused.stderr
    assert digest(store) == before  # the finished results are untouched

    source.write_text(original)  # the same code again: it resumes
    again = run(project, f"store={store}")
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout, again.stderr

    source.write_text(original + "\n# one more line\n")  # and overwrite=true starts anew
    anew = run(project, f"store={store}", "overwrite=true")
    assert anew.returncode == 0 and "found 0 of 9 blocks done" in anew.stdout, anew.stderr


def test_the_code_version_covers_the_whole_solver_and_the_deciding_pipeline_modules():
    import solver
    from pipeline import config

    covered = {p.name for p in (ROOT / "solver").glob("*.py")}
    assert {"_tableau.py", "_api.py", "_event.py", "_model.py", "__init__.py"} <= covered
    assert set(config._DECIDING) == {"config.py", "plan.py", "sampling.py", "execute.py",
                                     "lattice.py", "selection.py", "adaptive.py"}
    version = config.code_version()
    assert version.startswith(solver.code_version() + " pipeline+")


def test_an_edit_of_any_covered_file_changes_the_code_version(project):
    from pipeline import config

    def version() -> str:
        env = {**os.environ, "PYTHONPATH": str(project)}
        out = subprocess.run([sys.executable, "-c", "import pipeline.config as c; "
                              "print(c.code_version())"], cwd=project, env=env,
                             capture_output=True, text=True, timeout=120)  # fmt: skip
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    files = [f"solver/{p.name}" for p in sorted((ROOT / "solver").glob("*.py"))]
    files += [f"pipeline/{name}" for name in config._DECIDING]
    base = version()
    for rel in files:
        source = project / rel
        original = source.read_text()
        source.write_text(original + "\n# one more line\n")
        assert version() != base, rel
        source.write_text(original)
    assert version() == base


def test_other_code_and_another_configuration_are_both_named(project, tmp_path):
    store = tmp_path / "cube.zarr"
    assert run(project, f"store={store}").returncode == 0
    source = project / "solver" / "_tableau.py"
    source.write_text(source.read_text() + "\n# one more line\n")
    refused = run(project, f"store={store}", "sweep.seed=1")
    assert refused.returncode == 2
    assert "differing keys: sweep.seed" in refused.stderr
    old, new = versions(refused.stderr)
    assert old != new
    assert "rerun with the same configuration" not in refused.stderr  # it would not resume
