"""The layers only look down (docs/ARCHITECTURE.md): the solver never imports the pipeline
or any I/O, Dask or configuration package; planning imports no Dask, Zarr or xarray; each
pipeline module imports only the project modules its row of the table allows."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.studies import SWEEPS

pytestmark = pytest.mark.kernel_free  # no kernel to wait for (conftest)

ROOT = Path(__file__).resolve().parents[1]
HEAVY = {"dask", "distributed", "zarr", "xarray", "fsspec", "matplotlib", "tqdm", "dask_jobqueue"}
CONFIGURATION = {"hydra", "omegaconf"}

# pipeline module -> the pipeline modules it may import (anything else is a layer violation)
PIPELINE = {
    "sampling": set(),
    "units": set(),  # how a person reads a design: g in mm
    "location": set(),  # a path here or a URL elsewhere: the one test of it
    "meta": set(),  # a cube's root attributes, typed: their one reader
    "provenance": set(),
    # a package; the study registry (its kinds' configuration classes) only inside load and
    # register, never at import (test_what_an_import_loads)
    "config": {"provenance", "sampling", "studies"},
    "plan": {"config", "sampling"},
    "store": {"config", "location", "meta", "plan", "provenance"},  # a package
    "cluster": {"config"},
    "tasks": {"plan", "store"},  # what a worker does: it decides values
    "kernels": set(),  # the kernels ready before the first task
    "execute": {"config", "kernels", "plan", "store", "cluster", "tasks"},
    "analysis": {"sampling", "units"},
    "figures": {"analysis"},
    "report": {"analysis", "config", "figures", "meta", "units"},  # a package
    "job": {"config", "plan", "store"},
    "studies": {  # a package: the study registry, the one place that knows the kinds
        "analysis",
        "cluster",
        "config",
        "execute",
        "export",  # the export's table with each run's replicate (registry.table)
        "job",
        "kernels",
        "location",
        "plan",
        "provenance",
        "report",
        "store",
        "tasks",
        "units",
    },
    "export": {"analysis", "location"},
    "cli": {"cluster", "config", "execute", "export", "job", "location", "store", "studies"},
    "__main__": {"config", "cli"},
    "__init__": set(),
}
# what a study package (pipeline/studies/<kind>/) may import: the shared layers, the studies'
# shared base (``pipeline.studies.base``) and the job of a plan of blocks that every grid
# study shares (``pipeline.studies.blocks``), never another study's package
SHARED_LAYERS = {
    "analysis",
    "cluster",
    "config",
    "execute",
    "figures",
    "job",
    "location",
    "meta",
    "plan",
    "provenance",
    "report",
    "sampling",
    "store",
    "tasks",
    "units",
}
STUDY_PACKAGES = {"adaptive", "grid", "sobol"}
# pipeline module -> third-party packages it must not import
PIPELINE_FORBIDDEN = {
    "sampling": HEAVY | CONFIGURATION | {"solver"},
    "plan": HEAVY | {"hydra"},
    "provenance": HEAVY | CONFIGURATION,
    "config": HEAVY,  # hydra only inside register(): see the next test
    "analysis": {"solver", "dask", "distributed", "zarr", "matplotlib", "hydra", "omegaconf"},
    "export": {"dask", "distributed", "matplotlib", "hydra", "omegaconf"},
}
# a study package's module -> the project modules it may import, and no other: what is pure
# stays pure, and a layout a worker imports stays light
MODULE_IMPORTS = {
    "studies/adaptive/selection.py": set(),
    "studies/adaptive/lattice.py": set(),
    "studies/adaptive/console.py": {"pipeline.units"},
    "studies/adaptive/records.py": {"pipeline.meta"},
    "studies/adaptive/replay.py": {"pipeline.studies.adaptive.procedure"},
    "studies/grid/plan.py": {"pipeline.plan", "pipeline.sampling", "pipeline.studies.grid.conf"},
    "studies/sobol/plan.py": {"pipeline.plan", "pipeline.sampling", "pipeline.studies.sobol.conf"},
    "studies/grid/reproduction/measures.py": {
        "pipeline.analysis",
        "pipeline.location",
        "pipeline.meta",
    },
}
# a study package's module -> third-party packages it must not import
MODULE_FORBIDDEN = {
    "studies/adaptive/selection.py": HEAVY | CONFIGURATION | {"solver"},
    "studies/adaptive/lattice.py": HEAVY | CONFIGURATION | {"solver"},
    "studies/adaptive/replay.py": HEAVY | CONFIGURATION,  # the procedure on dense data
    "studies/grid/reproduction/measures.py": {"solver", "dask", "distributed"} | CONFIGURATION,
    "studies/grid/plan.py": HEAVY | {"hydra"},
    "studies/sobol/plan.py": HEAVY | {"hydra"},
}


@pytest.mark.parametrize("rel", sorted(MODULE_IMPORTS))
def test_a_study_packages_pure_modules_import_only_what_their_row_allows(rel):
    path = ROOT / "pipeline" / rel
    package = "pipeline." + ".".join(Path(rel).parent.parts)
    found = {m for m in imports(path, package) if m.split(".")[0] == "pipeline"}
    assert found <= MODULE_IMPORTS[rel], (
        f"pipeline/{rel} imports {sorted(found - MODULE_IMPORTS[rel])}"
    )


def imports(path: Path, package: str) -> set[str]:
    """Every module a file imports, anywhere in it (function-level imports included),
    relative imports resolved against ``package`` (the file's own)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                assert node.level <= package.count(".") + 1, f"{path}: beyond the top"
                base = package if node.level == 1 else package.rsplit(".", node.level - 1)[0]
                mod = f"{base}.{node.module}" if node.module else base
                out |= {mod} if node.module else {f"{base}.{a.name}" for a in node.names}
            else:
                out.add(node.module)
    return out


def top(names: set[str]) -> set[str]:
    return {n.split(".")[0] for n in names}


@pytest.mark.parametrize("path", sorted((ROOT / "solver").glob("*.py")), ids=lambda p: p.name)
def test_the_solver_imports_nothing_but_numerics(path):
    found = top(imports(path, "solver")) - {"solver", "__future__"}
    allowed_third_party = {"numpy", "numba"} | ({"scipy"} if path.name == "reference.py" else set())
    bad = {m for m in found if m not in allowed_third_party and m not in sys.stdlib_module_names}
    assert not bad, f"solver/{path.name} imports {sorted(bad)}"


def units() -> set[str]:
    """The pipeline's modules: its files, and its packages (a package is one unit)."""
    pipe = ROOT / "pipeline"
    files = {p.stem for p in pipe.glob("*.py")}
    packages = {p.parent.name for p in pipe.glob("*/__init__.py")}
    return files | packages


def unit_imports(name: str) -> set[str]:
    """Every module a unit imports, its own modules (a package's) left out."""
    path = ROOT / "pipeline" / name
    if path.is_dir():  # a package
        found = set().union(*(imports(f, f"pipeline.{name}") for f in sorted(path.glob("*.py"))))
        return {m for m in found if not m.startswith(f"pipeline.{name}")}
    return imports(path.with_suffix(".py"), "pipeline")


@pytest.mark.parametrize("name", sorted(PIPELINE), ids=lambda n: f"pipeline/{n}")
def test_pipeline_modules_import_only_the_layers_below(name):
    assert units() == set(PIPELINE)  # the table is complete
    found = unit_imports(name)
    internal = {m.split(".")[1] for m in found if m.startswith("pipeline.")}
    assert internal <= PIPELINE[name], f"pipeline/{name} imports {internal - PIPELINE[name]}"
    bad = top(found) & PIPELINE_FORBIDDEN.get(name, set())
    assert not bad, f"pipeline/{name} imports {sorted(bad)}"


def study_packages() -> set[str]:
    return {p.parent.name for p in (ROOT / "pipeline" / "studies").glob("*/__init__.py")}


@pytest.mark.parametrize("kind", sorted(STUDY_PACKAGES), ids=lambda k: f"studies/{k}")
def test_a_study_package_imports_the_shared_layers_and_no_other_study(kind):
    assert study_packages() == STUDY_PACKAGES  # the table is complete
    here = ROOT / "pipeline" / "studies" / kind
    found: set[str] = set()
    for path in sorted(here.rglob("*.py")):
        mine = imports(path, ".".join(path.parent.relative_to(ROOT).parts))  # its own package
        found |= {m for m in mine if not m.startswith(f"pipeline.studies.{kind}")}
        rel = str(path.relative_to(ROOT / "pipeline"))
        bad = top(mine) & MODULE_FORBIDDEN.get(rel, set())
        assert not bad, f"pipeline/{rel} imports {sorted(bad)}"
    internal = {m.split(".", 1)[1] for m in found if m.startswith("pipeline.")}
    studies = {m for m in internal if m.split(".")[0] == "studies"}
    assert studies <= {"studies.base", "studies.blocks"}, (
        f"studies/{kind} imports {sorted(studies)}"
    )
    layers = {m.split(".")[0] for m in internal - studies}
    assert layers <= SHARED_LAYERS, f"studies/{kind} imports {sorted(layers - SHARED_LAYERS)}"


def test_hydra_is_imported_by_config_only_to_register_the_schema_and_compose():
    """Hydra reads the command line in ``__main__``; in the pipeline, only the configuration
    package uses it: to register the schema, and to compose the configuration of a study
    that another study runs (the reproduction's)."""
    users = set()
    for path in sorted((ROOT / "pipeline" / "config").glob("*.py")):
        users |= _hydra_users(ast.parse(path.read_text()))
    assert users == {"register", "compose"}


def _hydra_users(tree: ast.AST) -> set[str]:
    """The functions of a module that import Hydra (and a module-level import, as ``<module>``)."""
    users = set()
    for n in tree.body if isinstance(tree, ast.Module) else []:
        if isinstance(n, ast.Import | ast.ImportFrom):
            names = {a.name for a in n.names} if isinstance(n, ast.Import) else {n.module}
            if "hydra" in top(names):
                users.add("<module>")
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef):
            for n in ast.walk(fn):
                names = (
                    {a.name for a in n.names}
                    if isinstance(n, ast.Import)
                    else {n.module}
                    if isinstance(n, ast.ImportFrom)
                    else set()
                )
                if "hydra" in top(names):
                    users.add(fn.name)
    return users


@pytest.mark.parametrize(
    "module, forbidden",
    [
        ("solver", HEAVY | CONFIGURATION | {"pipeline"}),
        ("pipeline.plan", HEAVY | {"hydra"}),
        ("pipeline.config", HEAVY | {"hydra"}),
        # a study's layout, which a worker imports to unpickle a plan: that study alone
        ("pipeline.studies.grid.plan", HEAVY | {"hydra"}),
        ("pipeline.studies.sobol.plan", HEAVY | {"hydra"}),
    ],
    ids=["solver", "pipeline.plan", "pipeline.config", "grid.plan", "sobol.plan"],
)
def test_what_an_import_loads(module, forbidden):
    code = f"import sys, {module}; print(sorted({{m.split('.')[0] for m in sys.modules}}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(eval(out.stdout))
    assert not loaded & forbidden, f"import {module} loads {sorted(loaded & forbidden)}"


SWEEP_KINDS = set(SWEEPS)
CLUSTER_KINDS = {"local", "address", "slurm", "serial", "CLUSTER_KINDS"}


def _kind_comparisons(path: Path) -> list[str]:
    """The places in a file that ask which kind a sweep is: a comparison with a kind's name
    or with a ``kind`` that is not the cluster's, and a kind's name as a dispatch key (a
    subscript, ``getattr``/``hasattr``, ``.get``, a dict literal's key)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name
        at = f"{where}:{getattr(node, 'lineno', 0)}: "
        if isinstance(node, ast.Subscript) and _named_kind(node.slice):
            found.append(at + ast.unparse(node))
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            by_name = isinstance(func, ast.Name) and func.id in ("getattr", "hasattr")
            if by_name and len(node.args) > 1 and _named_kind(node.args[1]):
                found.append(at + ast.unparse(node))
            if isinstance(func, ast.Attribute) and func.attr == "get" and _named_kind(node.args[0]):
                found.append(at + ast.unparse(node))
        elif isinstance(node, ast.Dict) and any(_named_kind(k) for k in node.keys if k):
            found.append(at + ast.unparse(node)[:80])
        if not isinstance(node, ast.Compare):
            continue
        sides = [node.left, *node.comparators]
        if any(ast.unparse(x).strip("'") in CLUSTER_KINDS for x in sides):
            continue  # which kind of cluster
        for side in sides:
            text = ast.unparse(side)
            kind = (isinstance(side, ast.Attribute) and side.attr == "kind") or (
                isinstance(side, ast.Subscript) and ast.unparse(side.slice) == "'kind'"
            )
            if _named_kind(side) or (kind and "cluster" not in text):
                found.append(at + ast.unparse(node))
    return found


def _named_kind(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and node.value in SWEEP_KINDS


# the registry, and the base's lookup of a companion cube by its kind: the one place that
# knows the kinds; the study packages are checked like every other module
REGISTRY = ("studies/registry.py", "studies/base.py")


def test_no_module_outside_the_study_registry_asks_which_kind_a_sweep_is():
    """The entry point chooses the study once (pipeline.studies); the rest is told by it."""
    every = sorted((ROOT / "pipeline").rglob("*.py"))
    inside = [p for p in every if p.relative_to(ROOT / "pipeline").as_posix() in REGISTRY]
    found = [line for p in every if p not in inside for line in _kind_comparisons(p)]
    assert not found, "\n".join(found)
    # the rule can fail: the registry itself compares kinds
    assert any(_kind_comparisons(p) for p in inside)


def test_the_kind_check_sees_subscripts_getattr_get_and_dict_keys(tmp_path):
    path = tmp_path / "probe.py"
    cases = {
        "x = stores['robust']": True,
        "x = getattr(cfg, 'adaptive')": True,
        "x = table.get('sobol', 0)": True,
        "x = {'sensitivity': 1}": True,
        "x = sweep.kind == 'robust'": True,
        "x = stores[ROW]": False,
        "x = cluster.kind == 'slurm'": False,
    }
    for code, want in cases.items():
        path.write_text(code + "\n")
        assert bool(_kind_comparisons(path)) == bool(want), code


def test_no_test_module_imports_another_or_the_conftest():
    """What the test modules share is in tests/helpers/; a test module is never imported."""
    tests = Path(__file__).resolve().parent
    for path in sorted(tests.glob("*.py")) + sorted((tests / "helpers").glob("*.py")):
        others = {m for m in imports(path, "tests") if m.split(".")[0].startswith("test_")}
        others |= {m for m in imports(path, "tests") if m == "conftest"}
        assert not others, f"{path.relative_to(tests)} imports {sorted(others)}"


# where JSON is parsed at all: the store's own files, the attributes' one reader, the line a
# compile-ahead process prints, and the reproduction's own record file
JSON_READERS = {"store", "meta.py", "kernels.py", "studies/grid/reproduction/measures.py"}


def test_no_module_but_the_store_and_the_meta_reader_parses_a_cubes_attributes():
    """A cube's JSON attributes are read by ``meta.CubeMeta`` (and inside the store): no
    other module calls ``json.loads``."""
    found = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        rel = path.relative_to(ROOT / "pipeline")
        if rel.parts[0] in JSON_READERS or rel.as_posix() in JSON_READERS:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "loads"
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id == "json"
            ):
                found.append(f"{rel}:{node.lineno}")
    assert not found, found


def test_every_reader_opens_a_cube_through_the_one_open_cube():
    """xarray opens a cube in one place (``analysis.open_cube``): no other module calls
    ``open_zarr`` or ``open_dataset``."""
    found = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        rel = path.relative_to(ROOT / "pipeline")
        if str(rel) == "analysis.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in ("open_zarr", "open_dataset")
            ):
                found.append(f"{rel}:{node.lineno}")
    assert not found, found


def test_the_configuration_takes_each_kind_from_the_registry_only_when_it_loads():
    """``import pipeline.config`` imports no study; ``config.sweeps()`` then gives every
    kind of the registry, and an unknown kind is one ConfigError naming the key."""
    code = (
        "import sys, pipeline.config as c\n"
        "assert not any(m.startswith('pipeline.studies') for m in sys.modules), 'imported'\n"
        "print(sorted(c.sweeps()))\n"
        "try:\n"
        "    c.sweep_kind('nonsense')\n"
        "except c.ConfigError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    kinds, error = out.stdout.splitlines()[:2]
    assert (
        eval(kinds)
        == sorted(SWEEP_KINDS)
        == [
            "adaptive",
            "reproduction",
            "robust",
            "sensitivity",
            "sobol",
        ]
    )
    assert "sweep.kind" in error and "nonsense" in error


@pytest.mark.parametrize("kind", sorted(SWEEPS))
def test_each_kind_names_its_cube_format_in_its_configuration_class(kind):
    from pipeline.config import SweepConf
    from pipeline.store import FAMILY, format_of
    from pipeline.store.base import _layout_format, _sealed_format

    cls = SWEEPS[kind]
    assert format_of(kind) == f"{FAMILY} v{cls.FORMAT}: {kind}"
    assert _sealed_format(format_of(kind)) and _layout_format(format_of(kind))
    assert not _sealed_format(f"{FAMILY} v{cls.SEALED_SINCE - 1}: {kind}")
    assert _sealed_format(f"{FAMILY} v{cls.SEALED_SINCE}: {kind}")
    assert not _layout_format(f"{FAMILY} v{cls.LAYOUT_SINCE - 1}: {kind}")
    # a kind this pipeline does not know (a damaged one) is held to every kind's first seal
    assert format_of("not_a_kind") == f"{FAMILY} v{SweepConf.FORMAT}: not_a_kind"
    assert _sealed_format(f"{FAMILY} v{SweepConf.SEALED_SINCE}: not_a_kind")
    assert not _sealed_format(f"{FAMILY} v{SweepConf.SEALED_SINCE - 1}: not_a_kind")


def _exists(module: str) -> bool:
    path = ROOT.joinpath(*module.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _names(package: str) -> set[str]:
    """The names a package's ``__init__`` binds at its top level."""
    tree = ast.parse(ROOT.joinpath(*package.split("."), "__init__.py").read_text())
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            out |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            out |= {t.id for t in targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            out.add(node.name)
    return out


def test_every_import_of_a_project_module_names_one_that_exists():
    """Relative imports resolved (function-level ones too, which run only when called): a
    moved module's ``from ..x import`` one level short fails here, not in a user's run."""
    missing = []
    for part in ("pipeline", "solver"):
        for path in sorted((ROOT / part).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1]  # the package a module (or an __init__) is in
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.ImportFrom):
                    continue
                if node.level:
                    base = ".".join(parts[: len(parts) - (node.level - 1)])
                    module = f"{base}.{node.module}" if node.module else base
                else:
                    module = node.module or ""
                if module.split(".")[0] not in ("pipeline", "solver"):
                    continue
                where = f"{path.relative_to(ROOT)}:{node.lineno}"
                if not _exists(module):
                    missing.append(f"{where}: {module}")
                elif node.module is None or (ROOT.joinpath(*module.split("."))).is_dir():
                    known = _names(module)
                    missing += [
                        f"{where}: {module}.{a.name}"
                        for a in node.names
                        if not _exists(f"{module}.{a.name}") and a.name not in known
                    ]
    assert not missing, "\n".join(missing)


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the docstring nodes of a module, its classes and its functions."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


@pytest.mark.parametrize("kind", ["adaptive", "sobol"])  # a word of its own (not "grid")
def test_a_study_is_named_in_code_by_its_package_and_the_registry_only(kind):
    """Outside its package and the registry, a study's kind appears in docstrings and
    comments only: no code names it (an identifier, an import, a string that is not a
    docstring), so no other module can depend on it."""
    found = []
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        rel = str(path.relative_to(ROOT / "pipeline"))
        if rel.startswith(f"studies/{kind}/") or rel == "studies/registry.py":
            continue
        tree = ast.parse(path.read_text())
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            text = None
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                text = None if id(node) in docs else node.value
            elif isinstance(node, ast.Name):
                text = node.id
            elif isinstance(node, ast.Attribute):
                text = node.attr
            elif isinstance(node, ast.ImportFrom):
                text = node.module or ""
            elif isinstance(node, ast.alias):
                text = node.name
            if text and re.search(rf"\b{kind}\b", text):
                found.append(f"{rel}:{getattr(node, 'lineno', '?')}: {text[:60]!r}")
    assert not found, found
