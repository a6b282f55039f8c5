"""What an adversarial pass broke in the stores, each made the way a user or a machine
would (a kill mid-resize, a flipped bit, a truncated or deleted chunk, a damaged
coordinate, a half-made root), and the pipeline run as a user runs it, in this process
(``cli.main`` on the composed configuration).  Each damage is named, by the report as an
`error:` line and by the resume, which computes again what it held; the answer and the
cube are then those of an undisturbed run, bit for bit."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr
from helpers.adaptive import SMALL, plan_inputs
from helpers.configs import compose_raw
from helpers.runs import QUICK, assert_same_cube, serial_reference

from pipeline import cli, store
from pipeline.studies.adaptive.cube import groups as adaptive_groups

ADAPTIVE = [*SMALL, "cluster=serial"]
GRID = [*QUICK, "cluster=serial", "progress=false"]


@pytest.fixture(scope="module")
def adaptive_reference(tmp_path_factory) -> tuple[Path, dict, xr.Dataset]:
    url = tmp_path_factory.mktemp("adaptive") / "ref.zarr"
    assert cli.main(compose_raw(*ADAPTIVE, f"store={url}")) == 0
    return url, _optimum(url), xr.open_zarr(url).load()


@pytest.fixture
def adaptive(tmp_path, adaptive_reference) -> Path:
    """A copy of the finished small adaptive study."""
    url = tmp_path / "a.zarr"
    shutil.copytree(adaptive_reference[0], url)
    return url


def _optimum(url: Path) -> dict:
    return json.loads(zarr.open_group(str(url), mode="r").attrs["optimum"])


def _chunk(url: Path, name: str, nth: int = 0) -> Path:
    return sorted(p for p in (url / name / "c").rglob("*") if p.is_file())[nth]


def _no_traceback(out: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in out.stderr + out.stdout, out.stderr


def _same_as_undisturbed(url: Path, reference) -> None:
    _, optimum, cube = reference
    assert _optimum(url) == optimum
    assert_same_cube(cube, xr.open_zarr(url).load())


def _flip_a_bit(chunk: Path) -> None:
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x01
    chunk.write_bytes(bytes(data))


# every group of arrays (runs, designs, decisions, rounds) loses a chunk; a run variable and
# a design coordinate are also truncated and damaged in place
DAMAGE = [
    ("deleted", n)
    for n in ("pi_imp", "status", "n_imp", "k_h1", "lattice_k", "level", "left", "round_J")
]
DAMAGE += [(how, n) for how in ("truncated", "bit flipped") for n in ("pi_imp", "lattice_k")]
DAMAGE += [("copied over by another of the array's", "pi_imp")]  # only its tag can tell
# the same chunk deleted from every array of its group: only what was written tells
DAMAGE += [("deleted from its whole group", n) for n in ("pi_imp", "lattice_k", "left")]


@pytest.mark.parametrize("how, name", DAMAGE)
def test_a_damaged_adaptive_chunk_is_named_by_the_report_and_computed_again(
    adaptive, adaptive_reference, cli_run, name, how
):
    chunk = _chunk(adaptive, name, nth=-1)
    rel = chunk.relative_to(adaptive).as_posix()
    if how == "deleted":
        chunk.unlink()
    elif how == "truncated":
        chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])
    elif how.startswith("copied"):
        shutil.copyfile(_chunk(adaptive, name, nth=0), chunk)
    elif how.startswith("deleted from"):
        group = next(g for g in adaptive_groups(_sampled_of(adaptive)) if name in g)
        for other in group:
            (adaptive / other / chunk.relative_to(adaptive / name)).unlink()
    else:
        _flip_a_bit(chunk)
    report = cli_run("action=report", f"store={adaptive}", f"report_dir={adaptive}-report")
    assert report.returncode == 2, report.stdout + report.stderr
    _no_traceback(report)
    assert rel in report.stderr and "run the same study again" in report.stderr
    out = cli_run(*ADAPTIVE, f"store={adaptive}")
    assert out.returncode == 0, out.stderr
    _no_traceback(out)
    assert rel in out.stdout and "computing again" in out.stdout
    _same_as_undisturbed(adaptive, adaptive_reference)


def _sampled_of(url: Path) -> tuple[str, ...]:
    return tuple(zarr.open_group(str(url), mode="r").attrs["sampled"])


def test_every_adaptive_array_is_checksummed(adaptive):
    for meta in adaptive.rglob("zarr.json"):
        node = json.loads(meta.read_text())
        if node.get("node_type") == "array" and meta.parent != adaptive / "case":
            names = [c["name"] for c in node["codecs"]]
            assert "crc32c" in names, (meta, names)


@pytest.mark.parametrize("dim", ["sample", "design"])
def test_a_kill_while_the_cube_grows_is_repaired_by_the_resume(
    adaptive, adaptive_reference, cli_run, dim
):
    """Killed after some arrays grew along ``dim`` and before the others did: arrays of
    different lengths.  The report says so in one line; the resume repairs it."""
    root = zarr.open_group(str(adaptive), mode="r+", use_consolidated=False)
    grown = root["pi_imp"]
    axis = ("case", "design", "sample").index(dim)
    shape = list(grown.shape)
    shape[axis] += 17
    grown.resize(tuple(shape))  # this one grew; the kill came before the others did
    report = cli_run("action=report", f"store={adaptive}", f"report_dir={adaptive}-report")
    assert report.returncode == 2, report.stdout + report.stderr
    _no_traceback(report)
    assert "was stopped while it grew" in report.stderr
    out = cli_run(*ADAPTIVE, f"store={adaptive}")
    assert out.returncode == 0, out.stderr
    xr.open_zarr(adaptive, consolidated=False)  # one length per dimension again
    _, optimum, cube = adaptive_reference
    assert _optimum(adaptive) == optimum
    again = xr.open_zarr(adaptive).load()
    for v in cube.data_vars:  # the same values where the undisturbed cube has them
        ref = cube[v].values
        got = again[v].values[tuple(slice(0, n) for n in ref.shape)]
        np.testing.assert_array_equal(got, ref, err_msg=v)


# --- the grid cube ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid_reference(tmp_path_factory) -> tuple[Path, xr.Dataset]:
    where = tmp_path_factory.mktemp("grid")
    ref = serial_reference(where, *QUICK)
    return where / "reference.zarr", ref


@pytest.fixture
def grid(tmp_path, grid_reference) -> Path:
    url = tmp_path / "c.zarr"
    shutil.copytree(grid_reference[0], url)
    return url


@pytest.mark.parametrize("how", ["deleted", "bit flipped"])
def test_a_damaged_coordinate_is_named_and_written_again(grid, grid_reference, cli_run, how):
    chunk = _chunk(grid, "gap")
    if how == "deleted":
        chunk.unlink()
    else:
        _flip_a_bit(chunk)
    report = cli_run("action=report", f"store={grid}", f"report_dir={grid}-report")
    assert report.returncode == 2, report.stdout + report.stderr
    _no_traceback(report)
    assert "gap/c/0" in report.stderr and "run the same sweep again" in report.stderr
    out = cli_run(*GRID, f"store={grid}")
    assert out.returncode == 0, out.stderr
    assert "gap/c/0" in out.stdout and "found 9 of 9 blocks done" in out.stdout
    assert_same_cube(grid_reference[1], xr.open_zarr(grid).load())


def test_every_grid_array_is_checksummed(grid):
    for meta in grid.rglob("zarr.json"):
        node = json.loads(meta.read_text())
        if node.get("node_type") == "array" and meta.parent != grid / "case":
            names = [c["name"] for c in node["codecs"]]
            assert "crc32c" in names, (meta, names)


def _without_attributes(url: Path) -> None:
    meta = json.loads((url / "zarr.json").read_text())
    meta["attributes"] = {}
    meta.pop("consolidated_metadata", None)
    (url / "zarr.json").write_text(json.dumps(meta))


def _left_before_its_attributes(url: Path) -> None:
    """What a kill leaves while the template is written, before the root's attributes:
    the arrays' metadata and no result chunk, and an empty root ``zarr.json``."""
    for v in store.RESULTS + store.SAMPLED:
        shutil.rmtree(url / v.name / "c", ignore_errors=True)
    shutil.rmtree(url / "_progress", ignore_errors=True)
    _without_attributes(url)


@pytest.mark.parametrize("overwrite", ["overwrite=false", "overwrite=true"])
@pytest.mark.parametrize("kind", ["grid", "adaptive"])
def test_a_root_left_without_its_attributes_is_made_anew(tmp_path, cli_run, kind, overwrite):
    """Killed before the root's attributes were written: an empty root `zarr.json`.  It is
    a half-made cube, remade as others are, with or without overwrite=true.  One that holds
    results is never removed."""
    args = GRID if kind == "grid" else ADAPTIVE
    url = tmp_path / "c.zarr"
    assert cli_run(*args, f"store={url}").returncode == 0
    _left_before_its_attributes(url)
    out = cli_run(*args, f"store={url}", overwrite)
    assert out.returncode == 0, out.stderr
    assert "making it anew" in out.stdout or overwrite == "overwrite=true", out.stdout
    _without_attributes(url)  # results in it, but no attributes: not ours to remove
    out = cli_run(*args, f"store={url}", overwrite)
    assert out.returncode == 2 and "is not a cube made by this pipeline" in out.stderr
    assert (url / "pi_imp" / "c").exists()


def test_a_report_dir_below_a_file_is_refused_before_any_run(tmp_path, cli_run):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    url = tmp_path / "c.zarr"
    out = cli_run(*GRID, f"store={url}", "report=true", f"report_dir={blocker / 'rep'}")
    assert out.returncode == 2, out.stderr
    _no_traceback(out)
    assert "report_dir" in out.stderr and "is a file" in out.stderr
    assert not url.exists()  # refused before anything was computed


def test_a_report_that_cannot_be_written_is_one_error_line(grid, cli_run, tmp_path):
    """Where the report cannot go (a read-only location; here below a regular file, which
    even root cannot write into), one `error:` line names it and the way out."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    out = cli_run("action=report", f"store={grid}", f"report_dir={blocker / 'rep'}")
    assert out.returncode == 2, out.stderr
    _no_traceback(out)
    assert out.stderr.startswith("error:") and "report_dir" in out.stderr, out.stderr


def test_an_adaptive_study_that_fills_the_disk_stops_with_one_error_line(
    tmp_path, adaptive_reference
):
    """A real tmpfs that fills mid-study: one `error:` line, what was stored is kept, and
    with room again the same command finishes with the undisturbed answer."""
    from helpers.runs import run_pipeline, tmpfs

    with tmpfs(tmp_path / "disk", "400k") as disk:
        url = disk / "a.zarr"
        out = run_pipeline(*ADAPTIVE, f"store={url}")
        _no_traceback(out)
        errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
        assert out.returncode == 1 and len(errors) == 1, out.stdout + out.stderr
        assert "No space left on device" in errors[0] and "run the same command again" in errors[0]
        assert "round 1" in out.stdout  # it stopped mid-study, not at its start
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        again = run_pipeline(*ADAPTIVE, f"store={url}")
        assert again.returncode == 0 and "(resumed)" in again.stdout, again.stderr
        assert _optimum(url) == adaptive_reference[1]


def test_the_adaptive_studys_sampled_inputs_are_the_grid_plans(adaptive_reference):
    """At every (case, design, sample) the adaptive study's screening ran, its stored k_h1,
    k_i and c_i are the grid plan's for the same seed: one column builder, one sampling
    (swapping two of them, or a case's draws, fails here)."""
    from helpers.configs import make

    from pipeline.studies import make_plan

    _, _, cube = adaptive_reference
    n = cube.sizes["sample"]
    ratios = sorted(set(cube["stiffness_ratio"].values.tolist()))
    gaps = sorted(set(cube["gap"].values.tolist()))
    cfg = make(
        "sweep=robust",
        "sweep.sampling=mc",
        "sweep.select=[deterministic,kh1_04]",
        f"sweep.stiffness_ratio=[{','.join(map(repr, ratios))}]",
        f"sweep.gap=[{','.join(map(repr, gaps))}]",
        f"sweep.samples={n}",
    )
    plan = make_plan(cfg.sweep)
    grid = plan_inputs(plan)
    checked = 0
    for ci in range(cube.sizes["case"]):
        for d in range(cube.sizes["design"]):
            if int(cube["stage"][d]) > 0:  # a later stage's samples are fresh draws
                continue
            k = ratios.index(float(cube["stiffness_ratio"][d]))
            g = gaps.index(float(cube["gap"][d]))
            ran = cube["status"].values[ci, d] >= 0
            for name in grid:
                stored = cube[name].values[ci, d][ran]
                np.testing.assert_array_equal(stored, grid[name][ci, k, g, : len(ran)][ran])
            checked += int(ran.sum())
    assert checked > 100  # every stored run of the screening was compared


# --- the root attributes: sealed ---------------------------------------------------------------


def _flip_in_root(url: Path, text: str, k: int, bit: int) -> None:
    """XOR ``bit`` of the byte ``k`` places after the first ``text`` in the root zarr.json
    (inside an attribute, a quote is written ``\\"``)."""
    file = url / "zarr.json"
    data = bytearray(file.read_bytes())
    at = data.index(text.encode()) + k
    data[at] ^= 1 << bit
    file.write_bytes(bytes(data))


def _files(url: Path) -> list[Path]:
    return sorted(p for p in url.rglob("*") if p.is_file())


def _refused(out: subprocess.CompletedProcess, *names: str) -> None:
    _no_traceback(out)
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert out.returncode == 2 and len(errors) == 1, out.stderr + out.stdout
    assert "do not match the digests written with them" in errors[0], errors
    for name in names:
        assert name in errors[0], errors


def _the_answer_text(url: Path) -> str:
    """The first figure of the adaptive answer's J as the root zarr.json writes it."""
    j = next(a["J"] for a in _optimum(url).values() if a.get("J"))
    return f'\\"J\\": {str(j)[:4]}'


@pytest.mark.parametrize("what", ["answer", "c_elec", "seal"])
def test_a_changed_root_attribute_of_an_adaptive_cube_is_named_and_nothing_is_read(
    adaptive, cli_run, what
):
    """A flipped digit of the recorded answer, of the recorded bound c_elec, or the seal
    deleted: the report, the export and the rerun each refuse with one `error:` line
    naming the attribute, and no file of the store changes."""
    if what == "answer":
        _flip_in_root(adaptive, _the_answer_text(adaptive), 8, 0)
        names = ("optimum",)
    elif what == "c_elec":
        _flip_in_root(adaptive, 'c_elec\\": 6.0', 10, 2)
        names = ("config",)
    else:
        root = zarr.open_group(str(adaptive), mode="r+", use_consolidated=False)
        attrs = dict(root.attrs)
        attrs.pop("seal")
        zarr.open_group(str(adaptive), mode="r+", use_consolidated=False).attrs.clear()
        zarr.open_group(str(adaptive), mode="r+", use_consolidated=False).attrs.update(attrs)
        names = ("seal (missing)",)
    before = {p: p.read_bytes() for p in _files(adaptive)}
    _refused(cli_run("action=report", f"store={adaptive}", "report=true"), *names)
    _refused(cli_run("action=export", f"store={adaptive}"), *names)
    _refused(cli_run(*ADAPTIVE, f"store={adaptive}"), *names)
    assert {p: p.read_bytes() for p in _files(adaptive)} == before


def test_a_changed_bound_of_a_grid_cube_is_named_by_the_rerun_and_the_report(grid, cli_run):
    _flip_in_root(grid, 'c_elec\\": 6.0', 10, 2)
    before = {p: p.read_bytes() for p in _files(grid)}
    _refused(cli_run(*GRID, f"store={grid}"), "config")
    _refused(cli_run("action=report", f"store={grid}"), "config")
    assert {p: p.read_bytes() for p in _files(grid)} == before


def test_a_finished_adaptive_cube_whose_template_mark_is_gone_is_never_removed(adaptive, cli_run):
    """The `template` attribute deleted, and with it the seal, as a repair by hand might:
    the store holds runs, so it is refused, not remade."""
    root = zarr.open_group(str(adaptive), mode="r+", use_consolidated=False)
    attrs = {k: v for k, v in root.attrs.items() if k not in ("template", "seal")}
    root.attrs.clear()
    zarr.open_group(str(adaptive), mode="r+", use_consolidated=False).attrs.update(attrs)
    before = _files(adaptive)
    out = cli_run(*ADAPTIVE, f"store={adaptive}")
    _no_traceback(out)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "holds computed runs, yet its root does not mark its template complete" in out.stderr
    assert _files(adaptive) == before


@pytest.mark.parametrize("how", ["bit flipped", "deleted"])
@pytest.mark.parametrize("name", ["case", "cov_k_h1", "law_k_h1"])
def test_a_damaged_case_axis_coordinate_is_named_and_written_again(
    adaptive, adaptive_reference, cli_run, name, how
):
    """The case names and each case's laws follow from the recorded configuration: one
    changed (a flipped bit, which may still decode, or a chunk deleted, read as its fill)
    is named by the report, and the rerun writes it again, to the undisturbed cube."""
    chunk = _chunk(adaptive, name)
    if how == "deleted":
        chunk.unlink()
    else:
        data = bytearray(chunk.read_bytes())
        data[len(data) // 2] ^= 0x01
        chunk.write_bytes(bytes(data))
    report = cli_run("action=report", f"store={adaptive}")
    _no_traceback(report)
    assert report.returncode == 2, report.stdout + report.stderr
    assert f"case-axis coordinates {name} are not as" in report.stderr, report.stderr
    out = cli_run(*ADAPTIVE, f"store={adaptive}")
    assert out.returncode == 0, out.stderr
    assert f"case-axis coordinates not as written: {name}: written again" in out.stdout
    _same_as_undisturbed(adaptive, adaptive_reference)
    assert cli_run("action=report", f"store={adaptive}").returncode == 0


def test_attributes_and_their_seal_are_one_write_of_the_root(tmp_path, monkeypatch):
    """A kill between two writes of the root left an attribute beside the seal of its old
    value, and the resume refused its own cube: the attributes and their seal are written
    in one write of the root's zarr.json."""
    url = tmp_path / "r.zarr"
    root = zarr.open_group(url, mode="w")
    store.write_attrs(root, {"format": "x", "events": "{}"})
    writes = []
    put = zarr.storage.LocalStore.set

    async def counted(self, key, value):
        writes.append(key)
        return await put(self, key, value)

    monkeypatch.setattr(zarr.storage.LocalStore, "set", counted)
    store.write_attrs(root, {"events": '{"a": 1}', "rounds": 3})
    assert writes == ["zarr.json"]
    attrs = store.root_attrs(str(url))  # checked against the seal: passes
    assert attrs["events"] == '{"a": 1}' and attrs["rounds"] == 3


def _rename_dimension(file: Path) -> None:
    meta = json.loads(file.read_text())
    meta["dimension_names"] = [d.replace("sample", "samples") for d in meta["dimension_names"]]
    file.write_text(json.dumps(meta))


def _change_consolidated_copy(file: Path) -> None:
    """A unit changed in the root's consolidated copy of the array's metadata (what xarray
    reads), the array's own zarr.json left as it was."""
    root = file.parent.parent / "zarr.json"
    meta = json.loads(root.read_text())
    entry = meta["consolidated_metadata"]["metadata"][file.parent.name]
    entry["attributes"]["units"] = "V"
    root.write_text(json.dumps(meta))


ARRAY_METADATA = {
    "its consolidated copy changed": _change_consolidated_copy,
    "truncated": lambda f: f.write_bytes(f.read_bytes()[:100]),
    "removed": Path.unlink,
    "a dimension renamed": _rename_dimension,
    "a unit changed": lambda f: f.write_text(f.read_text().replace('"units": "W"', '"units": "V"')),
}


@pytest.mark.parametrize(
    "kind, name, how",
    [
        ("adaptive", "pi_imp", "truncated"),
        ("adaptive", "status", "removed"),
        ("adaptive", "pi_imp", "a dimension renamed"),
        ("grid", "pi_imp", "a unit changed"),
        ("grid", "pi_elec", "its consolidated copy changed"),
    ],
)
def test_damaged_array_metadata_is_one_error_line_and_nothing_is_removed(
    request, cli_run, kind, name, how
):
    """An array's zarr.json truncated, removed or edited (taken, before, for a kill while the
    arrays grew, and grown to phantom designs): the report, the export and the rerun each
    refuse in one `error:` line naming the file, and no file of the store changes."""
    url = request.getfixturevalue(kind)
    file = url / name / "zarr.json"
    ARRAY_METADATA[how](file)
    before = {p: p.read_bytes() for p in _files(url)}
    study = ADAPTIVE if kind == "adaptive" else GRID
    for args in (["action=report"], ["action=export"], study):
        out = cli_run(*args, f"store={url}")
        _no_traceback(out)
        errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
        assert out.returncode == 2 and len(errors) == 1, out.stderr + out.stdout
        assert "metadata of its arrays is not as it was made" in errors[0], errors
        assert f"{file} (" in errors[0] or "consolidated copy of" in errors[0], errors
    assert {p: p.read_bytes() for p in _files(url)} == before


def test_a_report_or_export_of_a_store_a_study_writes_is_one_line(adaptive, cli_run):
    """A report read the arrays while a driver grew them (a traceback: conflicting sizes),
    and could rewrite a grid cube's completion record beside it: a reader holds the
    store's lock, and a store a study holds is told in one line."""
    import os

    with store.exclusive(str(adaptive)):  # as a running study holds it
        for action in ("action=report", "action=export"):
            out = cli_run(action, f"store={adaptive}")
            _no_traceback(out)
            errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
            assert out.returncode == 2 and len(errors) == 1, out.stderr + out.stdout
            assert f"is being written by a running study (pid {os.getpid()} on" in errors[0]
    with store.exclusive(str(adaptive), reader=True):  # and a study waits for a report
        out = cli_run(*ADAPTIVE, f"store={adaptive}")
        assert out.returncode == 2 and "is in use by another run" in out.stderr, out.stderr
    assert cli_run("action=report", f"store={adaptive}").returncode == 0


def test_an_export_of_an_unfinished_adaptive_study_says_it_is_partial(adaptive, cli_run):
    from pipeline.store.base import SEAL, seal_of

    root = zarr.open_group(str(adaptive), mode="r+", use_consolidated=False)
    attrs = {k: v for k, v in root.attrs.items() if k not in ("optimum", SEAL)}
    root.attrs.put({**attrs, SEAL: seal_of(attrs)})  # as a study stopped before its answer
    out = cli_run("action=export", f"store={adaptive}")
    assert out.returncode == 0, out.stderr
    assert "a partial cube: its study has not finished (run it again to resume)" in out.stdout
    import warnings

    with warnings.catch_warnings(record=True) as caught:  # no consolidated copy: no warning
        warnings.simplefilter("always")
        report = cli_run("action=report", f"store={adaptive}")
    assert report.returncode == 0 and "is unfinished" in report.stdout, report.stderr
    assert not [w for w in caught if "consolidated" in str(w.message)], caught


def test_a_config_hash_that_is_not_its_result_config_s_digest_is_refused(grid, cli_run):
    """config_hash and result_config rewritten apart, with a seal made to match (as a
    repair by hand might): the hash is checked against the configuration it names."""
    from pipeline.store.base import SEAL, seal_of

    root = zarr.open_group(str(grid), mode="r+", use_consolidated=False)
    attrs = {k: v for k, v in root.attrs.items() if k != SEAL}
    attrs["config_hash"] = "0" * 64
    root.attrs.put({**attrs, SEAL: seal_of(attrs)})
    for args in (["action=report"], GRID):
        out = cli_run(*args, f"store={grid}")
        _no_traceback(out)
        assert out.returncode == 2, out.stdout + out.stderr
        assert "its `config_hash` is not the digest of its recorded `result_config`" in out.stderr
