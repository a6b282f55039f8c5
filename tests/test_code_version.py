"""A cube is resumed only by code that computes the same numbers.  The code version is a
syntax digest of the code that decides them (the solver's computing modules, and the
pipeline's sampling, columns, plan, tasks, lattice, selection and rounds): a docstring, a
comment, a reformatting or a function moved between covered modules keeps it, so a cube
made before such an edit resumes; a changed constant or expression changes it, and the
resume is refused, naming both versions and the ways on."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import solver
from pipeline import provenance
from solver import _cache

ROOT = Path(__file__).resolve().parents[1]
SMALL = [
    "sweep=smoke",
    "sweep.samples=2",
    "solver.T=0.5",
    "cluster=serial",
    "report=false",
    "progress=false",
]
# c_int = 2 zeta_int sqrt(m_h k_h1): a changed factor changes every impacting run.
CONSTANT = ("q[Q_CINT] = 2.0 * p[_I_ZETA]", "q[Q_CINT] = 2.5 * p[_I_ZETA]")


def _digest(*sources: str) -> str:
    return solver.syntax_digest([textwrap.dedent(s).encode() for s in sources])


A = '''
"""Module a."""
import math

K = 2.0


def f(x, y=1):
    """Twice x."""
    return K * x + y  # a comment


class C:
    """A class."""

    def g(self):
        return math.sqrt(2.0)
'''
B = """
def h(z):
    return -z
"""


@pytest.mark.parametrize(
    "a, b",
    [
        (A.replace('"""Twice x."""', '"""Twice x, and more words."""'), B),
        (A.replace('"""Module a."""', ""), B),
        (A.replace('"""A class."""\n', ""), B),
        (A.replace("# a comment", "# another comment\n    # and one more"), B),
        (A.replace("return K * x + y", "return (\n        K * x\n        + y\n    )"), B),
        (A.replace("import math", "from math import pi\nimport math"), B),
        # f moved from a to b, and the files in the other order
        (
            B + "\n\n" + A[A.index("def f") : A.index("class C")],
            A.replace(A[A.index("def f") : A.index("class C")], ""),
        ),
    ],
    ids=[
        "docstring",
        "module-docstring",
        "class-docstring",
        "comment",
        "layout",
        "import",
        "moved",
    ],
)
def test_the_syntax_digest_keeps_what_cannot_change_a_value(a, b):
    assert _digest(a, b) == _digest(A, B)


@pytest.mark.parametrize(
    "a",
    [
        A.replace("K = 2.0", "K = 2.5"),
        A.replace("K * x + y", "K * x - y"),
        A.replace("y=1", "y=2"),
        A.replace("def f(", "def f2("),
        A.replace("math.sqrt(2.0)", "math.sqrt(3.0)"),
        A + "\nL = 1\n",
    ],
    ids=["constant", "expression", "default", "renamed", "method", "new-assignment"],
)
def test_the_syntax_digest_follows_what_can(a):
    assert _digest(a, B) != _digest(A, B)


def test_the_code_version_covers_the_solver_and_the_deciding_pipeline_code():
    computing = {p.name for p in _cache.computing_sources()}
    every = {p.name for p in (ROOT / "solver").glob("*.py")}
    assert computing == every - {"reference.py", "nondim.py"}
    assert set(provenance.DECIDING) == {
        "sampling.py",
        "plan.py",
        "tasks.py",
        "studies/adaptive/lattice.py",
        "studies/adaptive/selection.py",
        "studies/adaptive/procedure.py",
        "studies/adaptive/runs.py",
        "studies/grid/plan.py",
        "studies/sobol/plan.py",
    }
    assert provenance.code_version().startswith(solver.code_version() + " pipeline+")
    # the digests are of the files as imported, which are the files on disk here
    assert _cache.digest() == _cache.source_digest()
    files = [ROOT / "pipeline" / n for n in provenance.DECIDING]
    assert provenance.pipeline_digest() == solver.syntax_digest(files)


def test_a_study_package_names_its_own_deciding_modules(tmp_path):
    """A new study package's ``DECIDING`` joins the digest, read from its text."""
    (tmp_path / "studies" / "mine").mkdir(parents=True)
    (tmp_path / "studies" / "mine" / "__init__.py").write_text(
        '"""A study of my own."""\n\nDECIDING = ("rules.py", "plan.py")\n'
    )
    (tmp_path / "studies" / "other").mkdir()
    (tmp_path / "studies" / "other" / "__init__.py").write_text("X = 1\n")
    assert provenance.study_deciding(tmp_path) == (
        "studies/mine/rules.py",
        "studies/mine/plan.py",
    )


@pytest.mark.parametrize(
    "rel",
    [f"solver/{p.name}" for p in _cache.computing_sources()]
    + [f"pipeline/{n}" for n in provenance.DECIDING],
)
def test_a_changed_value_in_any_covered_file_changes_its_digest(rel):
    part = "solver" if rel.startswith("solver/") else "pipeline"
    files = (
        [p for p in _cache.computing_sources()]
        if part == "solver"
        else [ROOT / "pipeline" / n for n in provenance.DECIDING]
    )
    sources = [p.read_bytes() for p in files]
    i = [str(p.relative_to(ROOT)) for p in files].index(rel)
    base = solver.syntax_digest(sources)
    commented = sources.copy()
    commented[i] += b"\n# one more comment\n"
    assert solver.syntax_digest(commented) == base
    changed = sources.copy()
    changed[i] += b"\n_ONE_MORE = 1\n"
    assert solver.syntax_digest(changed) != base


# --- end to end: a cube made by this checkout, resumed (or refused) by an edited copy -----------


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A finished smoke cube made by this checkout (its kernels are compiled already)."""
    store = tmp_path_factory.mktemp("made") / "cube.zarr"
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", *SMALL, f"store={store}"],
        cwd=store.parent,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    return store


@pytest.fixture
def project(tmp_path, made):
    """A copy of the project's packages, importable ahead of the installed ones, and a copy
    of the finished cube."""
    dest = tmp_path / "proj"
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    shutil.copytree(ROOT / "solver", dest / "solver", ignore=ignore)
    shutil.copytree(ROOT / "pipeline", dest / "pipeline", ignore=ignore)
    shutil.copytree(ROOT / "conf", dest / "pipeline" / "conf", ignore=ignore, dirs_exist_ok=True)
    shutil.copytree(made, tmp_path / "cube.zarr")
    return dest


def run(project: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(project)}
    store = project.parent / "cube.zarr"
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *SMALL, f"store={store}", *overrides],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def tree_digest(path: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(path)).encode() + p.read_bytes())
    return h.hexdigest()


def versions(stderr: str) -> tuple[str, str]:
    m = re.search(r"computed by code version (.+?); this is code version (.+?), ", stderr)
    assert m, stderr
    return m.group(1), m.group(2)


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, (path, old)
    path.write_text(text.replace(old, new))


def test_a_cube_resumes_after_docstring_comment_and_move_edits(project):
    event = project / "solver" / "_event.py"
    text = event.read_text()
    first = text.index('"""') + 3
    event.write_text(text[:first] + "Edited: " + text[first:] + "\n# one more comment\n")
    tasks = project / "pipeline" / "tasks.py"
    edit(tasks, '"""Solve one block and write it.', '"""Solve one block, and then write it.')
    # a function moved from one covered module to another
    procedure = project / "pipeline" / "studies" / "adaptive" / "procedure.py"
    src = procedure.read_text()
    start = src.index("def stacked(")
    end = src.index("\n\n\n", start) + 3
    moved = src[start:end]
    procedure.write_text(src[:start] + src[end:])
    edit(
        procedure,
        "from .records import Answer",
        "from ...tasks import stacked\nfrom .records import Answer",
    )
    tasks.write_text(tasks.read_text() + "\n\n" + moved)
    again = run(project)
    assert again.returncode == 0, again.stderr
    assert "found 9 of 9 blocks done" in again.stdout


def test_a_cube_resumes_after_a_console_a_figure_and_a_dashboard_edit(project):
    """What prints, draws or serves decides no value: a reworded answer line, a figure's
    new title and a changed dashboard probe keep the code version, and the cube resumes.
    A changed constant of the selection is refused."""
    edit(
        project / "pipeline" / "studies" / "adaptive" / "console.py",
        'f"adaptive optimum per case, {sweep.bound}, indifference zone delta "',
        'f"the adaptive answer per case, {sweep.bound}, indifference zone delta "',
    )
    edit(
        project / "pipeline" / "studies" / "grid" / "figures.py",
        'fig.suptitle(f"Fig. {num}: {LABELS[var]} through the maximum", y=1.02)',
        'fig.suptitle(f"Figure {num}: {LABELS[var]} through the best design", y=1.04)',
    )
    edit(
        project / "pipeline" / "execute.py",
        "with urllib.request.urlopen(link, timeout=5) as page:",
        "with urllib.request.urlopen(link, timeout=7) as page:",
    )
    again = run(project)
    assert again.returncode == 0, again.stderr
    assert "found 9 of 9 blocks done" in again.stdout
    edit(
        project / "pipeline" / "studies" / "adaptive" / "selection.py",
        "risk: float = 0.0",
        "risk: float = 0.01",
    )
    refused = run(project)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    old, new = versions(refused.stderr)
    assert old != new and old.split()[0] == new.split()[0]  # the pipeline's part differs


def test_a_cube_resumes_after_a_reformatting(project):
    for part in ("solver", "pipeline"):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "ruff",
                "format",
                "--quiet",
                "--line-length",
                "79",
                str(project / part),
            ],
            check=True,
        )
    assert (project / "solver" / "_event.py").read_text() != (
        ROOT / "solver" / "_event.py"
    ).read_text()
    again = run(project)
    assert again.returncode == 0, again.stderr
    assert "found 9 of 9 blocks done" in again.stdout


def test_a_cube_is_not_resumed_after_a_changed_constant(project):
    store = project.parent / "cube.zarr"
    before = tree_digest(store)
    edit(project / "solver" / "_model.py", *CONSTANT)
    refused = run(project)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "found 9 of 9 blocks done" not in refused.stdout
    old, new = versions(refused.stderr)
    assert old != new and old.split()[1] == new.split()[1]  # the solver's part differs
    assert "overwrite=true" in refused.stderr and "another store" in refused.stderr
    assert tree_digest(store) == before  # the finished results are untouched
    edit(project / "solver" / "_model.py", *CONSTANT[::-1])  # the same code again: resumes
    again = run(project)
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout, again.stderr


def test_other_code_and_another_configuration_are_both_named(project):
    edit(project / "pipeline" / "sampling.py", "VARIABLES = (", "VARIABLES: tuple = (")
    refused = run(project, "sweep.seed=1")
    assert refused.returncode == 2
    assert "differing keys: sweep.seed" in refused.stderr
    old, new = versions(refused.stderr)
    assert old != new and old.split()[0] == new.split()[0]  # the pipeline's part differs
    assert "rerun with the same configuration" not in refused.stderr  # it would not resume


def test_a_kept_digest_is_that_of_the_same_bytes_and_a_damaged_one_is_not_believed(
    tmp_path, monkeypatch
):
    """The digest of a set of sources is kept where the kernels' cache may be, named by the
    SHA-256 of their bytes: the same bytes find it, other bytes do not, a kept file that is
    not a digest is digested again and replaced, and a place that cannot be written is
    passed for the next."""
    from solver import _cache

    (tmp_path / "blocked").write_text("a file where a directory should be")
    places = [tmp_path / "blocked" / "x", tmp_path / "cache"]
    monkeypatch.setattr(_cache, "_memos", lambda raw: [p / "syntax-digests" / raw for p in places])
    a, b = b"x = 1\n", b"x = 2\n"
    first = _cache.syntax_digest([a])
    kept = list((tmp_path / "cache" / "syntax-digests").iterdir())
    assert len(kept) == 1 and kept[0].read_text() == first
    assert _cache.syntax_digest([a]) == first and _cache.syntax_digest([b]) != first
    assert len(list((tmp_path / "cache" / "syntax-digests").iterdir())) == 2
    kept[0].write_text("not a digest")
    assert _cache.syntax_digest([a]) == first and kept[0].read_text() == first
    monkeypatch.setattr(_cache, "_memos", lambda raw: [])
    assert _cache.syntax_digest([a]) == first  # nowhere to keep it: digested all the same
