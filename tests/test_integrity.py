"""A store tells the truth about itself (issue 11): a chunk lost, truncated or damaged in
place, damaged metadata, a lost completion record, a full disk, concurrent drivers.  Each
case is made on a real Zarr store by the means a user or a machine would (deleting,
truncating, flipping bytes, filling a real tmpfs), and the pipeline is run as a user runs
it: its entry point (``cli.main`` on the composed configuration, in this process, which
keeps the suite fast), and the CLI in a subprocess where a process boundary matters (the
full disk, concurrent drivers, exit codes)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from helpers.configs import make
from helpers.runs import (
    QUICK,
    assert_same_cube,
    run_pipeline,
    serial_reference,
    tmpfs,
    unsealed_root,
)

from pipeline import store
from pipeline.job import ProgressLog

SERIAL = [*QUICK, "cluster=serial"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> xr.Dataset:
    return serial_reference(tmp_path_factory.mktemp("ref"), *QUICK)


@pytest.fixture
def finished(tmp_path, cli_run) -> Path:
    """A finished (and consolidated) QUICK cube."""
    url = tmp_path / "c.zarr"
    out = cli_run(*SERIAL, f"store={url}")
    assert out.returncode == 0, out.stderr
    return url


def _chunks(url: Path, name: str) -> list[Path]:
    return sorted(p for p in (url / name / "c").rglob("*") if p.is_file())


def _flip_a_byte(chunk: Path) -> None:
    """Damage a chunk in place, keeping its size: only its checksum can tell."""
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))


def _no_traceback(out: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in out.stderr and "Traceback" not in out.stdout, out.stderr


def test_a_lost_chunk_is_found_and_computed_again(finished, reference, cli_run):
    lost = _chunks(finished, "pi_imp")[4]
    lost.unlink()
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 0, out.stderr
    rel = lost.relative_to(finished).as_posix()
    assert f"chunks not as written: {rel} (missing): computing again" in out.stdout
    assert "found 8 of 9 blocks done" in out.stdout and "computing 1 blocks" in out.stdout
    assert_same_cube(xr.open_zarr(finished).load(), reference)


def test_a_truncated_chunk_is_computed_again_and_named_by_the_report(finished, reference, cli_run):
    cut = _chunks(finished, "n_imp")[2]
    data = cut.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    rel = cut.relative_to(finished).as_posix()
    report = cli_run("action=report", f"store={finished}")
    assert report.returncode == 2, report.stderr
    _no_traceback(report)
    assert (
        f"{rel} ({len(data) // 2} bytes, written as {len(data)}); run the same sweep again"
    ) in report.stderr
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 0, out.stderr
    assert f"{rel} ({len(data) // 2} bytes, written as {len(data)}): computing again" in out.stdout
    assert_same_cube(xr.open_zarr(finished).load(), reference)


def test_a_chunk_damaged_in_place_fails_its_checksum_with_a_clear_error(
    finished, reference, cli_run
):
    hit = _chunks(finished, "pi_elec")[7]
    _flip_a_byte(hit)
    rel = hit.relative_to(finished).as_posix()
    out = cli_run("action=report", f"store={finished}")
    assert out.returncode == 2, out.stderr
    _no_traceback(out)
    assert (
        f"{rel} (fails its checksum); run the same sweep again (not action=report) to "
        "compute them again"
    ) in out.stderr
    out = cli_run(*SERIAL, f"store={finished}")  # the way out the message gives
    assert out.returncode == 0 and "computing 1 blocks" in out.stdout, out.stderr
    assert_same_cube(xr.open_zarr(finished).load(), reference)


def test_a_chunk_damaged_in_place_is_found_by_the_resume(finished, reference, cli_run):
    """The resume reads every done chunk's bytes: one damaged in place is computed again
    (it was found only once the study read it, and stopped)."""
    hit = _chunks(finished, "pi_imp")[2]
    _flip_a_byte(hit)
    out = cli_run(*SERIAL, f"store={finished}")
    _no_traceback(out)
    rel = hit.relative_to(finished).as_posix()
    assert out.returncode == 0, out.stderr
    assert f"{rel} (fails its checksum): computing again" in out.stdout
    assert "found 8 of 9 blocks done" in out.stdout
    assert_same_cube(xr.open_zarr(finished).load(), reference)


def test_a_chunk_copied_over_another_of_its_size_is_found_by_its_tag(finished, reference, cli_run):
    """Three chunks of one variable copied over three others of the same size: each decodes
    and passes its CRC-32C, and only the tag of its place, inside it, tells.  The report
    names them; the rerun computes their blocks again, to the undisturbed cube."""
    chunks = _chunks(finished, "pi_imp")
    by_size: dict[int, list[Path]] = {}
    for c in chunks:
        by_size.setdefault(c.stat().st_size, []).append(c)
    pairs = [(a, b) for same in by_size.values() for a, b in zip(same, same[1:], strict=False)]
    pairs = [(a, b) for a, b in pairs if a.read_bytes() != b.read_bytes()][:3]
    assert pairs, "no two chunks of one size to copy"
    for a, b in pairs:
        shutil.copyfile(a, b)
    rels = [b.relative_to(finished).as_posix() for _, b in pairs]
    report = cli_run("action=report", f"store={finished}")
    assert report.returncode == 2, report.stdout + report.stderr
    _no_traceback(report)
    assert f"{rels[0]} (another place's chunk, by its tag)" in report.stderr, report.stderr
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 0, out.stderr
    assert all(rel in out.stdout for rel in rels) and "computing again" in out.stdout
    assert_same_cube(xr.open_zarr(finished).load(), reference)


@pytest.mark.parametrize(
    "which",
    [
        "pi_imp/zarr.json",
        "zarr.json",
        "gap/zarr.json",
        "_progress/zarr.json",
        "_progress/done/zarr.json",
    ],
)
def test_damaged_metadata_is_named_and_nothing_is_touched(finished, which, cli_run):
    (finished / which).write_text('{"zarr_format": 3, "node_ty')
    before = sorted(p.relative_to(finished) for p in finished.rglob("*"))
    for args in (SERIAL, ["action=report"]):
        out = cli_run(*args, f"store={finished}")
        assert out.returncode == 2, out.stderr
        _no_traceback(out)
        assert out.stderr.startswith("error: "), out.stderr
        if which.startswith("_progress"):  # the record as a whole is named
            assert f"its completion record {finished}/_progress is damaged" in out.stderr
        elif which == "zarr.json":
            assert f"{finished / which}" in out.stderr and "is damaged" in out.stderr
        else:  # against the layout the root recorded
            assert "the metadata of its arrays is not as it was made" in out.stderr
            assert f"{finished / which} (unreadable" in out.stderr
    assert sorted(p.relative_to(finished) for p in finished.rglob("*")) == before


def test_a_lost_completion_record_is_an_error_not_a_deletion(finished, cli_run):
    shutil.rmtree(finished / "_progress")  # the consolidated metadata still lists it
    for args in (SERIAL, ["action=report"]):
        out = cli_run(*args, f"store={finished}")
        assert out.returncode == 2, out.stderr
        _no_traceback(out)
        assert f"its completion record {finished}/_progress is damaged (it is missing)" in (
            out.stderr
        )
        assert "nothing was computed or removed" in out.stderr
    assert len(_chunks(finished, "pi_imp")) == 9  # the data is still there


def test_flags_are_read_from_the_store_not_its_consolidated_metadata(finished, cli_run):
    import zarr

    assert store.consolidated(str(finished))
    prog = zarr.open_group(str(finished), mode="r+", use_consolidated=False)["_progress"]
    prog["nbytes"][3] = 0  # written after the consolidation: block 3 as never recorded
    prog["done"][3] = 0
    assert store.done_flags(str(finished)).tolist() == [1, 1, 1, 0, 1, 1, 1, 1, 1]
    shutil.rmtree(finished / "_progress" / "nbytes")  # the consolidated copy still lists it
    with pytest.raises(store.StoreError, match="completion record .* is damaged"):
        store.done_flags(str(finished))


def test_the_completion_record_is_read_in_a_few_requests(tmp_path):
    from pipeline.studies import make_plan

    cfg = make(
        "sweep=smoke",
        "sweep.samples=40000",
        "sweep.chunks.sample=2",
        "sweep.chunks.gap=1",
        "cluster=serial",
    )
    plan = make_plan(cfg.sweep)
    assert len(plan.blocks) == 9 + 2 * 9 * 20_000
    url = tmp_path / "big.zarr"
    target = store.create(str(url), plan, cfg)
    assert len([p for p in url.rglob("*") if p.is_file()]) < 60  # metadata, no chunk
    meta = json.loads((url / "_progress" / "done" / "zarr.json").read_text())
    assert meta["chunk_grid"]["configuration"]["chunk_shape"] == [8192]
    store.mark_done(target, [(b.index, (1,) * 11) for b in plan.blocks])
    files = [p for p in (url / "_progress").rglob("*") if p.is_file()]
    n_chunks = -(-len(plan.blocks) // 8192)
    assert len(files) == 3 + 2 * n_chunks  # the group's and arrays' metadata, and the chunks
    assert store.done_flags(str(url)).all()


def test_a_full_disk_stops_at_the_first_failed_write_and_keeps_what_is_done(tmp_path, cli_run):
    # 81 blocks of one run each, each writing a file per variable: the disk fills after
    # some of them, whatever the runs cost
    many = [*SERIAL, "sweep.chunks.gap=1", "sweep.chunks.sample=1"]
    reference = serial_reference(tmp_path, *many)
    with tmpfs(tmp_path / "disk", "1500k") as disk:
        url = disk / "c.zarr"
        out = run_pipeline(*many, f"store={url}")
        _no_traceback(out)
        errors = [line for line in out.stderr.splitlines() if line.startswith("error:")]
        assert out.returncode == 1 and len(errors) == 1, out.stderr  # not one per block
        assert "No space left on device" in errors[0] and "run the same command again" in errors[0]
        n_done = int(store.done_flags(str(url)).sum())
        assert n_done < 81 and f"({n_done} of 81)" in errors[0]
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        again = cli_run(*many, f"store={url}")  # the same command
        assert again.returncode == 0, again.stderr
        assert f"found {n_done} of 81 blocks done" in again.stdout
        assert_same_cube(xr.open_zarr(url).load(), reference)


def test_a_disk_full_before_the_template_is_a_clear_error(tmp_path):
    with tmpfs(tmp_path / "disk", "16k") as disk:
        out = run_pipeline(*SERIAL, f"store={disk / 'c.zarr'}")
    _no_traceback(out)
    assert out.returncode == 2, out.stderr
    assert "could not be made (OSError: [Errno 28] No space left on device" in out.stderr


def test_a_read_only_location_is_a_clear_error(tmp_path, cli_run):
    with tmpfs(tmp_path / "ro", "1m", "ro") as ro:
        out = cli_run(*SERIAL, f"store={ro / 'c.zarr'}")
    _no_traceback(out)
    assert out.returncode == 2 and "cannot be made (OSError: [Errno 30] Read-only" in out.stderr


def test_a_damaged_completion_record_is_named(finished, cli_run):
    chunk = finished / "_progress" / "done" / "c" / "0"
    chunk.write_bytes(chunk.read_bytes()[:3])
    out = cli_run(*SERIAL, f"store={finished}")
    _no_traceback(out)
    assert out.returncode == 2, out.stderr
    assert f"its completion record {finished}/_progress is damaged (" in out.stderr
    assert len(_chunks(finished, "pi_imp")) == 9


def test_concurrent_drivers_one_holds_the_store_and_none_breaks_it(tmp_path, reference):
    url = tmp_path / "c.zarr"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "pipeline", *SERIAL, f"store={url}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(4)
    ]
    outs = [(p.communicate(timeout=300)[1], p.returncode) for p in procs]
    for stderr, code in outs:
        assert "Traceback" not in stderr, stderr
        assert code == 0 or (code == 2 and "is in use by another run (pid " in stderr), stderr
    assert sum(code == 0 for _, code in outs) >= 1
    again = run_pipeline(*SERIAL, f"store={url}")
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout
    assert_same_cube(xr.open_zarr(url).load(), reference)


def test_a_store_below_a_regular_file_is_a_clear_error(tmp_path, cli_run):
    (tmp_path / "afile").write_text("x")
    out = cli_run(*SERIAL, f"store={tmp_path / 'afile' / 'c.zarr'}")
    _no_traceback(out)
    assert out.returncode == 2 and "is a file, not a directory" in out.stderr, out.stderr


def test_an_earlier_format_is_refused_not_resumed(finished, cli_run):
    unsealed_root(finished, format="vibro-impact-rdo cube v1")  # it had no seal
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 2 and "a cube of an earlier format" in out.stderr, out.stderr
    report = cli_run("action=report", f"store={finished}")
    assert report.returncode == 2 and "a cube of an earlier format" in report.stderr
    again = cli_run(*SERIAL, f"store={finished}", "overwrite=true")
    assert again.returncode == 0 and "found 0 of 9 blocks done" in again.stdout


def test_an_earlier_format_is_told_before_its_configuration_is_read(finished, cli_run):
    unsealed_root(
        finished,
        format="vibro-impact-rdo cube v1",
        config='{"sweep": {"kind": "robust", "no such key": 1}}',
    )
    report = cli_run("action=report", f"store={finished}")
    assert report.returncode == 2 and "a cube of an earlier format" in report.stderr


def test_progress_lines_in_a_log():
    lines: list[str] = []
    now = [0.0]
    log = ProgressLog(1000, clock=lambda: now[0], say=lines.append)
    for _ in range(100):  # 10 runs per second for 100 s: a line every 10 s and 10 %
        now[0] += 1.0
        log.update(10)
    assert len(lines) == 10 and lines[-1] == "progress: 1000/1000 runs (100%), 10 runs/s, ETA 0 s"
    assert lines[0] == "progress: 100/1000 runs (10%), 10 runs/s, ETA 90 s"
    lines.clear()
    log = ProgressLog(1000, clock=lambda: now[0], say=lines.append)
    for _ in range(10):  # fast: 10 % every 0.1 s, so the 10 s rule spaces the lines
        now[0] += 0.1
        log.update(100)
    assert lines == ["progress: 1000/1000 runs (100%), 1000 runs/s, ETA 0 s"]


def test_progress_lines_of_a_long_study_come_at_least_every_minute():
    """78 M runs at 1,000 runs/s: 10 % takes over two hours, yet a line comes once 10 s
    have passed and then at least every 60 s (as blocks finish, one a second here)."""
    lines: list[str] = []
    now = [0.0]
    log = ProgressLog(78_000_000, clock=lambda: now[0], say=lines.append)
    times = []
    for _ in range(600):
        now[0] += 1.0
        log.update(1000)
        if len(lines) > len(times):
            times.append(now[0])
    assert times[0] == 10.0
    assert max(b - a for a, b in zip(times, times[1:], strict=False)) <= 60.0
    assert len(times) == 10 and times[-1] <= 600.0
    assert lines[0] == "progress: 10000/78000000 runs (0%), 1000 runs/s, ETA 77990 s"


def test_progress_lines_when_output_is_not_a_terminal(tmp_path, cli_run):
    out = cli_run(*SERIAL, f"store={tmp_path / 'c.zarr'}")
    assert out.returncode == 0, out.stderr
    last = [line for line in out.stdout.splitlines() if line.startswith("progress: ")]
    assert last and last[-1].startswith("progress: 81/81 runs (100%), ")
    quiet = cli_run(*SERIAL, f"store={tmp_path / 'd.zarr'}", "progress=false")
    assert "progress: " not in quiet.stdout


def test_stored_sizes_match_the_chunks(finished):
    record = store.read_record(str(finished))
    for j, name in enumerate(record.names):
        sizes = sorted(p.stat().st_size for p in _chunks(finished, name))
        assert sizes == sorted(record.nbytes[:, j].tolist()), name
    assert json.loads((finished / "pi_imp" / "zarr.json").read_text())["codecs"][-1]["name"] == (
        "crc32c"
    )
    assert np.all(record.done == 1)


def test_tasks_grow_with_the_measured_block_time_and_with_the_cluster():
    from pipeline.execute import TaskSizer, task_seconds

    assert task_seconds(2) == 1.0 and task_seconds(100) == pytest.approx(2.0)
    assert task_seconds(1000) == pytest.approx(20.0)
    sizer = TaskSizer(task_seconds(2))
    ones = [1.0] * 1000  # blocks of one run each
    assert sizer.size(ones, remaining=1000, slots=4) == 1  # nothing measured yet: one block
    sizer.observe([(0.1, 1.0), (0.1, 1.0)])  # two blocks of one run, 0.1 s each
    assert sizer.size(ones, remaining=1000, slots=4) == 10  # 1 s of 0.1-s blocks
    assert sizer.size(ones, remaining=40, slots=4) == 2  # but every slot keeps four tasks'
    assert sizer.size(ones, remaining=3, slots=4) == 1
    # blocks that hold more runs are fewer to a task: measured on one-run blocks (a
    # deterministic case), a task of six-run blocks (a random case) still lasts about 1 s
    assert sizer.size([6.0] * 1000, remaining=1000, slots=4) == 1
    assert sizer.size([6.0] * 1000, remaining=1000, slots=1) == 1
    sizer.observe([(0.6, 6.0)] * 4)
    assert sizer.size([3.0] * 1000, remaining=1000, slots=4) == 3


def test_a_store_not_marked_complete_but_with_done_blocks_is_not_removed(finished, cli_run):
    unsealed_root(finished, drop=("complete",))  # as before its last root write
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 2 and "is not marked complete, yet records 9 blocks" in out.stderr
    assert len(_chunks(finished, "pi_imp")) == 9


def test_a_lost_chunk_of_the_flags_is_set_again_from_the_recorded_sizes(finished, cli_run):
    """The flags' chunk deleted: every block's sizes are still recorded (they are written
    after its data, before its flag), so its blocks count as done, their chunks checked as
    any done block's, and nothing is computed again (all 9 were)."""
    (finished / "_progress" / "done" / "c" / "0").unlink()
    out = cli_run(*SERIAL, f"store={finished}")
    assert out.returncode == 0 and "found 9 of 9 blocks done" in out.stdout, out.stderr
    export = cli_run("action=export", f"store={finished}")
    assert export.returncode == 0 and "partial" not in export.stdout, export.stdout
