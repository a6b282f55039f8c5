"""Shared fixtures.

* The numba kernels compile once per session (and load from the on-disk cache after the
  first session), on the first call below.  Under pytest-xdist the workers take turns, by a
  file lock beside the cache: the first compiles, the others load what it cached (numba's
  cache is not safe against processes compiling the same kernel at once).
* No test leaves a process behind (``no_process_left``): each test process is a child
  subreaper, so that what a killed child leaves (a driver's LocalCluster workers, say) is
  still its descendant; whatever a test started and did not end is killed after it, with
  its whole tree, and the test fails naming it.
* ``scaled(seconds)``: a time limit stretched by how loaded the machine is (and by
  ``VIBRO_RDO_TIME_SCALE``), for the limits that guard against a hang.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import time

import psutil
import pytest
from helpers.kernels import compile_kernels, one_compiler


def pytest_xdist_auto_num_workers(config) -> int | None:
    """``-n auto``: one xdist worker more than the cores (the README's command caps it at 4).
    Many tests spend part of their time waiting on processes of their own (a driver, a
    SLURM job, a scheduler), so one worker per core left a core partly idle: on the 2-core
    machine ``.ci/run`` took 806 s of pytest with 2 workers and 745 s with 3.
    ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides when it is set."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None  # xdist's own hook reads it
    return (os.cpu_count() or 1) + 1


# Under ``--dist loadfile`` each module is one xdist worker's, and a module is handed out
# when a worker is free, in collection order.  These take the longest (wall time, on the
# 2-core machine), so they go first: started last, test_slurm (minutes of waiting on its
# jobs) ran alone at the end.  test_adaptive needs no kernel, so the second worker runs it
# while the first compiles them.  The rest follow in their own order.
LONGEST_FIRST = (
    "test_slurm.py",
    "test_adaptive.py",
    "test_config.py",
    "test_parameters.py",
    "test_plan.py",
    "test_architecture.py",
    "test_chance.py",
    "test_replay.py",
    "test_adaptive_study.py",
    "test_s3.py",
    "test_pipeline.py",
    "test_store_damage.py",
    "test_integrity.py",
    "test_s3_lease.py",
    "test_reproduction.py",
    "test_scheduler.py",
    "test_edges.py",
    "test_analysis.py",
    "test_model_variants.py",
)


# The extended tier (``-m extended``, README "Testing"): the checks that stop, kill, race or
# churn real processes for half a minute or more each, and further cases of a kind the
# default tier already holds one of.  The README's default command (and so CI) leaves them
# out to stay within its 10 minutes on the 2-core machine; each is run before a change is
# called done.  An entry is a test (every case of it) or one case, ``name[id]``; one that
# names nothing collected stops the run (a renamed test would silently leave the tier).
EXTENDED = (
    # local adaptive study: the SIGKILL at a random moment (the deterministic stops stay),
    # two drivers, a held store, Ctrl-C, and further stops of kinds the default tier has
    "test_adaptive_study.py::test_a_driver_killed_mid_round_resumes_to_the_same_answer_bit_for_bit",
    "test_adaptive_study.py::test_a_second_driver_on_the_same_store_is_refused_and_the_first_finishes",
    "test_adaptive_study.py::test_a_store_held_by_another_run_is_refused_naming_it",
    "test_adaptive_study.py::test_a_killed_holder_leaves_no_lock",
    "test_adaptive_study.py::test_ctrl_c_keeps_the_runs_and_exits_130",
    "test_adaptive_study.py::test_the_report_sets_the_answer_beside_a_grid_study_found_beside_it",
    "test_adaptive_study.py::test_a_stop_between_a_resize_and_its_coordinate_resumes",
    "test_adaptive_study.py::test_runs_stored_out_of_order_and_in_parts_resume_to_the_same_answer",
    # damage: one case of each kind stays in the default tier
    "test_store_damage.py::test_an_adaptive_study_that_fills_the_disk_stops_with_one_error_line",
    # local grid runs and their clusters
    "test_pipeline.py::test_an_unreachable_scheduler_is_a_clear_error",
    "test_pipeline.py::test_a_store_left_before_its_completion_record_is_made_anew",
    "test_integrity.py::test_a_full_disk_stops_at_the_first_failed_write_and_keeps_what_is_done",
    "test_edges.py::test_a_dashboard_host_this_machine_cannot_listen_at_is_one_error_line",
    "test_analysis.py::test_the_report_takes_its_parameters_from_the_cube_not_the_command",
    "test_startup.py::test_a_cold_cache_compiles_once_and_says_so",
    "test_pipeline.py::test_a_worker_lost_while_the_kernels_load_on_a_local_cluster",
    "test_pipeline.py::test_an_address_that_is_not_a_scheduler_is_a_clear_error_within_the_timeout",
    "test_pipeline.py::test_a_scheduler_without_workers_stops_with_a_clear_error",
    "test_pipeline.py::test_a_replaced_store_is_never_written_through_old_handles",
    "test_integrity.py::test_concurrent_drivers_one_holds_the_store_and_none_breaks_it",
    "test_integrity.py::test_the_completion_record_is_read_in_a_few_requests",
    "test_edges.py::test_no_dashboard_serves_no_page",
    "test_startup.py::test_a_worker_without_the_drivers_cache_is_said",
    "test_cache.py::test_a_source_edited_after_import_never_names_the_cache",
    "test_cache.py::test_read_only_install_falls_back_to_a_keyed_per_user_cache",
    "test_code_version.py::test_a_cube_resumes_after_a_reformatting",
    "test_reproduction.py::test_the_script_runs_the_same_study_and_reuses_every_finished_store",
    "test_reproduction.py::test_the_main_report_explains_each_row_from_the_reproduction_beside_it",
    "test_reproduction.py::test_a_stopped_reproduction_says_so_and_keeps_its_blocks",
    # a running scheduler: workers and the driver killed (its one end-to-end run stays)
    "test_scheduler.py::test_a_worker_killed_mid_sweep",
    "test_scheduler.py::test_the_driver_killed_mid_sweep_resumes",
    "test_scheduler.py::test_a_worker_killed_mid_round_gives_the_same_answer",
    "test_scheduler.py::test_a_worker_lost_while_the_kernels_load_on_a_scheduler",
    # SLURM: jobs cancelled, churned and killed, the controller gone (the sweep on its
    # jobs, over TLS, and the refused and failing jobs stay)
    "test_slurm.py::test_worker_jobs_that_end_mid_study_are_replaced_and_the_cube_is_the_serial_one",
    "test_slurm.py::test_a_killed_driver_s_jobs_stop_and_the_same_command_resumes",
    "test_slurm.py::test_a_driver_whose_slurm_controller_goes_away_stops_with_one_error_line",
    "test_slurm.py::test_ctrl_c_on_slurm_keeps_what_is_done_cancels_the_jobs_and_exits_130",
    "test_slurm.py::test_a_worker_job_cancelled_while_the_kernels_load",
    "test_slurm.py::test_a_queue_that_takes_fewer_jobs_than_asked_runs_on_those_it_took",
    # S3: many chunks per prefix, an endpoint that never answers, the lease races (the
    # sweep on S3, a stopped holder and a stalled renewal stay)
    "test_s3.py::test_a_partial_resume_on_s3_with_many_chunks_per_directory",
    "test_s3.py::test_an_unreachable_endpoint_or_missing_credentials_is_one_error_line",
    "test_s3_lease.py::test_a_held_lease_refuses_a_second_driver_and_a_stale_one_is_taken_over",
    "test_s3_lease.py::test_an_adaptive_driver_that_loses_its_lease_stops_at_its_next_write",
    "test_s3_lease.py::test_two_drivers_at_once_on_one_s3_store",
)
# and these cases, (module, test): ids, of tests whose other cases stay in the default tier
EXTENDED_CASES = {
    ("test_adaptive_study.py", "test_a_driver_stopped_at_any_write_resumes_to_the_same_answer"): (
        "register-3",
        "write_points-1",
        "write_points-4",
        "_resize-7",
        "write_state-3",
    ),
    ("test_oracles.py", "test_work_energy_balance"): ("1e-05-impacting-ark548",),
    ("test_store_damage.py", "test_a_damaged_case_axis_coordinate_is_named_and_written_again"): (
        "case-deleted",
        "cov_k_h1-bit flipped",
        "cov_k_h1-deleted",
        "law_k_h1-bit flipped",
        "law_k_h1-deleted",
    ),
    ("test_store_damage.py", "test_a_root_left_without_its_attributes_is_made_anew"): (
        "grid-overwrite=false",
        "adaptive-overwrite=true",
        "adaptive-overwrite=false",
    ),
    (
        "test_store_damage.py",
        "test_a_damaged_adaptive_chunk_is_named_by_the_report_and_computed_again",
    ): (
        "deleted-n_imp",
        "deleted-k_h1",
        "deleted-level",
        "deleted-left",
        "deleted-round_J",
        "truncated-lattice_k",
        "bit flipped-lattice_k",
        "deleted from its whole group-lattice_k",
        "deleted from its whole group-left",
    ),
    (
        "test_model_variants.py",
        "test_the_contact_velocity_switch_against_an_independent_hybrid_reference",
    ): ("printed",),
}


def _mark_extended(config, items) -> None:
    named = set(EXTENDED) | {
        f"{m}::{t}[{c}]" for (m, t), ids in EXTENDED_CASES.items() for c in ids
    }
    found = set()
    for item in items:
        test = f"{item.path.name}::{item.originalname}"
        case = f"{test}[{item.callspec.id}]" if hasattr(item, "callspec") else test
        if hit := named & {test, case}:
            item.add_marker(pytest.mark.extended)
            found |= hit
    if config.args_source == pytest.Config.ArgsSource.TESTPATHS and (stale := named - found):
        raise pytest.UsageError(f"conftest.EXTENDED names no collected test: {sorted(stale)}")


def pytest_configure(config) -> None:
    if hasattr(config.option, "loadscopereorder"):  # xdist would order modules by size
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items) -> None:
    _mark_extended(config, items)
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # a stable sort


_compiled = False


@pytest.fixture(autouse=True)
def compiled_kernels(request):
    """The kernels compiled (or loaded) once per process before its first test that may
    call them; a module marked ``kernel_free`` runs without them, and fails a test of its
    own that reached one (it would have compiled unguarded, beside another process)."""
    global _compiled
    if request.node.get_closest_marker("kernel_free") is not None:
        yield
        if not _compiled and (used := _kernels_used()):
            pytest.fail(f"a kernel_free test called numba kernels: {used}")
        return
    if not _compiled:
        with one_compiler():
            compile_kernels()
        _compiled = True
    yield


def _kernels_used() -> list[str]:
    from numba.core.dispatcher import Dispatcher

    return sorted(
        f"{name}.{attr}"
        for name, module in list(sys.modules.items())
        if name == "solver" or name.startswith("solver.")
        for attr, obj in list(vars(module).items())
        if isinstance(obj, Dispatcher) and obj.overloads
    )


@pytest.fixture
def cli_run(capsys):
    """The pipeline's entry point (``cli.main`` on the composed configuration) in this
    process, which keeps the suite fast: a CompletedProcess-like result."""
    import subprocess

    from helpers.configs import compose_raw

    from pipeline import cli

    def go(*overrides: str) -> subprocess.CompletedProcess:
        capsys.readouterr()
        code = cli.main(compose_raw(*overrides))
        out = capsys.readouterr()
        return subprocess.CompletedProcess(overrides, code, out.out, out.err)

    return go


# Processes of the interpreter's own machinery, started once and kept for the session.
_KEPT = ("multiprocessing.resource_tracker", "multiprocessing.forkserver")
_GRACE = 15.0  # s for what a test closed to exit on its own


def _subreaper() -> None:
    """Make this process adopt its orphaned descendants (Linux's PR_SET_CHILD_SUBREAPER),
    so that a child killed with children of its own leaves them in sight."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)


_subreaper()


def _descendants() -> dict[int, psutil.Process]:
    out = {}
    for p in psutil.Process().children(recursive=True):
        try:
            if p.status() == psutil.STATUS_ZOMBIE:
                if p.ppid() == os.getpid():
                    with contextlib.suppress(ChildProcessError):
                        os.waitpid(p.pid, os.WNOHANG)  # an adopted orphan that ended
                continue
            if not any(k in " ".join(p.cmdline()) for k in _KEPT):
                out[p.pid] = p
        except psutil.Error:
            continue
    return out


def _started_since(before: set[int]) -> list[psutil.Process]:
    """The descendants started since ``before`` by the test itself: not those that a
    process alive before it started (a module's scheduler whose nanny restarts a killed
    worker, say)."""
    out = []
    for pid, p in _descendants().items():
        if pid in before:
            continue
        try:
            owners = {a.pid for a in p.parents()}
        except psutil.Error:
            continue
        if not owners & before:
            out.append(p)
    return out


def kill_tree(procs: list[psutil.Process]) -> None:
    """SIGTERM, then SIGKILL after 5 s, to each of ``procs`` and their descendants."""
    every = {p.pid: p for p in procs}
    for p in procs:
        with contextlib.suppress(psutil.Error):
            every.update({c.pid: c for c in p.children(recursive=True)})
    for p in every.values():
        with contextlib.suppress(psutil.Error):
            p.send_signal(signal.SIGTERM)
    _, alive = psutil.wait_procs(list(every.values()), timeout=5)
    for p in alive:
        with contextlib.suppress(psutil.Error):
            p.kill()
    psutil.wait_procs(alive, timeout=5)
    _descendants()  # reaps the adopted ones


@pytest.fixture(autouse=True)
def no_process_left():
    """Whatever a test started is gone after it: what is left after a grace period is
    killed with its tree, and the test fails naming it."""
    before = set(_descendants())
    yield
    deadline = time.monotonic() + _GRACE
    while (left := _started_since(before)) and time.monotonic() < deadline:
        time.sleep(0.2)
    if left:
        named = []
        for p in left:
            with contextlib.suppress(psutil.Error):
                named.append(f"pid {p.pid}: {' '.join(p.cmdline())[:200]}")
        kill_tree(left)
        pytest.fail(f"the test left {len(left)} processes running (killed now): {named}")
