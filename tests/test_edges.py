"""The edges a hostile or hurried user reaches first: text that would reach a shell, what
the run exposes on the network, the command line Hydra cannot read, names that would leave
``results/``, steps no stability bound allows, durations no step budget allows, and one
``error:`` line with exit status 2 for each."""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
import xarray as xr
from helpers.configs import make
from helpers.runs import run_pipeline, scaled
from hydra import compose, initialize_config_module

import solver
from pipeline import store
from pipeline.__main__ import error_line
from pipeline.config import ConfigError, register
from pipeline.studies.grid.robust import ROBUST

register()

CONTROL = "short\ntouch /tmp/vibro-rdo-injected"


def one_error_line(out: subprocess.CompletedProcess) -> str:
    """The run's stderr is one `error:` line (Hydra's or the process's logging aside)."""
    lines = [ln for ln in out.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
    assert out.returncode == 2, out.stdout + out.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    assert "Traceback" not in out.stderr
    return lines[0]


# --- 1. no shell lines from the configuration ------------------------------------------------


@pytest.mark.parametrize(
    "override, key",
    [
        (f'cluster.queue="{CONTROL}"', "cluster.queue"),
        (f'cluster.account="{CONTROL}"', "cluster.account"),
        (
            f'cluster.job_extra_directives=["--qos=low","{CONTROL}"]',
            "cluster.job_extra_directives[1]",
        ),
        ('cluster.interface="lo\\rx"', "cluster.interface"),
        ('cluster.memory="4GB\\n#SBATCH --x"', "cluster.memory"),
    ],
)
def test_control_characters_in_a_field_of_the_job_script_are_refused(override, key):
    with pytest.raises(ConfigError, match=re.escape(f"`{key}` must be text without control")):
        make("cluster=slurm", override.replace("\\n", "\n").replace("\\r", "\r"))


def test_the_dry_run_prints_no_script_with_a_line_of_its_own(cli_run):
    out = cli_run("cluster=slurm", "cluster.dry_run=true", f'cluster.queue="{CONTROL}"')
    assert out.returncode == 2 and "`cluster.queue`" in out.stderr
    assert "touch" not in out.stdout and "#SBATCH" not in out.stdout
    good = cli_run("cluster=slurm", "cluster.dry_run=true", "cluster.queue=short")
    assert good.returncode == 0 and "#SBATCH -p short" in good.stdout


# --- 2. the dashboard on loopback, printed where it listens ----------------------------------


def test_the_dashboard_listens_on_loopback_by_default():
    for cluster in ("local", "slurm"):
        assert make(f"cluster={cluster}").cluster.dashboard_address == "127.0.0.1:8787"


@pytest.mark.parametrize("value", ["garbage", "host:", ":99999", "1.2.3.4:80:1", "http://x:1"])
def test_a_malformed_dashboard_address_is_one_error_line(value):
    with pytest.raises(ConfigError, match=r"`cluster.dashboard_address` must be HOST:PORT"):
        make(f"cluster.dashboard_address={value}")


def _listening(proc: psutil.Process) -> set[tuple[str, int]]:
    out = set()
    for p in [proc, *proc.children(recursive=True)]:
        try:
            conns = p.net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        out |= {(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN}
    return out


def _local_run(tmp_path, dashboard: str, look=lambda listening: None):
    """A local run with one worker and the dashboard at ``dashboard``: its `dask:` line,
    the sockets the driver and its workers listen on once it is printed, what ``look``
    found at them while the run went on, its exit code and its stderr."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pipeline",
            "sweep=smoke",
            "sweep.samples=60",
            "cluster.n_workers=1",
            f"cluster.dashboard_address={dashboard}",
            f"store={tmp_path / 'c.zarr'}",
            "report=false",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        line, t0 = "", time.monotonic()
        while not line.startswith("dask: ") and time.monotonic() - t0 < scaled(120):
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        listening = _listening(psutil.Process(proc.pid))
        found = look(listening)
        _, err = proc.communicate(timeout=scaled(300))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return line, listening, found, proc.returncode, err


def test_a_local_run_listens_on_loopback_only_and_prints_its_real_dashboard(tmp_path):
    """Every socket the driver and its workers listen on is on loopback; the dashboard's
    port is taken, so another is used, without a warning, and the line names it."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        line, listening, _, code, err = _local_run(tmp_path, f"127.0.0.1:{taken}")
    assert code == 0, err
    m = re.fullmatch(r"dask: 1 worker, dashboard http://127\.0\.0\.1:(\d+)/status\n", line)
    assert m, line
    port = int(m[1])
    assert port != taken and ("127.0.0.1", port) in listening, (line, listening)
    assert listening and all(ip in ("127.0.0.1", "::1") for ip, _ in listening), listening
    assert "already in use" not in err


def _answers(port: int, path: str) -> int | None:
    """The HTTP status 127.0.0.1:port answers for ``path``; None if it does not speak HTTP."""
    import http.client
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code
    except (OSError, ValueError, http.client.HTTPException):
        return None


def test_no_dashboard_serves_no_page(tmp_path):
    """`cluster.dashboard_address=null`: the console says so, and no socket the driver and
    its workers listen on serves a page (distributed's HTTP servers answered /info,
    /json/identity.json and /metrics, dashboard or not)."""
    paths = ("/info", "/json/identity.json", "/metrics", "/health", "/status")
    line, listening, pages, code, err = _local_run(
        tmp_path,
        "null",
        lambda listening: {
            (port, path): _answers(port, path) for _, port in listening for path in paths
        },
    )
    assert code == 0, err
    assert "no dashboard" in line, line
    assert listening and not [k for k, v in pages.items() if v == 200], pages


def test_a_dashboard_host_this_machine_cannot_listen_at_is_one_error_line(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "sweep=smoke",
            "cluster.dashboard_address=192.0.2.1:8792",  # TEST-NET-1: no host of ours
            f"store={tmp_path / 'c.zarr'}",
        ],
        capture_output=True,
        text=True,
        timeout=scaled(120),
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert "`cluster.dashboard_address` '192.0.2.1:8792': this machine cannot listen at" in (
        out.stderr
    )


# --- 4. the command line Hydra cannot read: one error line -----------------------------------


def _compose_error(*overrides: str) -> BaseException:
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        try:
            compose(config_name="config", overrides=list(overrides))
        except Exception as exc:  # noqa: BLE001 - the error under test
            return exc
    raise AssertionError(f"{overrides} composed")


@pytest.mark.parametrize(
    "override, line",
    [
        ("sweep.samples=abc", "`sweep.samples` must be an integer; got 'abc'"),
        ("sweep.samples=1.5", "`sweep.samples` must be an integer; got '1.5'"),
        ("solver.T=true", "`solver.T` must be a number; got 'True'"),
        ("overwrite=maybe", "`overwrite` must be true or false; got 'maybe'"),
        ("solver.max_steps=1e20", "`solver.max_steps` must be an integer; got '1e+20'"),
        ("nosuch=1", "`nosuch` is not a key of the configuration (`python -m pipeline"),
        (
            "sweep.sampels=3",
            "`sweep.sampels` is not a key of the configuration; did you mean `sweep.samples`?",
        ),
        (
            "sweep=nosuch",
            "`sweep` must be one of adaptive, parameters, reproduction, robust, sensitivity, "
            "smoke, sobol; got 'nosuch'",
        ),
        (
            "store=/tmp/ü.zarr",
            "`store`: Hydra cannot read the value '/tmp/ü.zarr' unquoted at 'ü'; quote it",
        ),
        ("store=~/x.zarr", "`store`: Hydra cannot read the value '~/x.zarr' unquoted at '~'"),
        (  # a name Hydra's grammar refuses: the key is to blame, not the value
            "sweep.cases.1abc.r.cov=0.1",
            "`sweep.cases.1abc.r.cov`: Hydra cannot read the key: its name '1abc' must start",
        ),
        (  # a new key of a mapping wants a +
            "sweep.fixed.c_ext=0",
            "`sweep.fixed.c_ext` is a new key of the mapping `sweep.fixed`: Hydra adds a key "
            "with a leading +",
        ),
    ],
)
def test_an_override_hydra_refuses_is_one_line_with_the_key_the_value_and_the_rule(override, line):
    assert error_line(_compose_error(override)).startswith(line)


def test_the_command_line_s_errors_are_one_line_and_exit_2():
    for args, says in [
        (["sweep.samples=abc"], "`sweep.samples` must be an integer"),
        (["store=/tmp/a", "b"], "the argument 'b' is not KEY=VALUE (a value with a space"),
        (["sweep=nosuch"], "`sweep` must be one of"),
        (["cluster.dashboard_address=garbage"], "`cluster.dashboard_address` must be"),
    ]:
        assert says in one_error_line(run_pipeline(*args)), args


def test_a_quoted_path_with_spaces_unicode_and_a_tilde_is_taken(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    cfg = make('store="~/my runs/ü.zarr"', 'report_dir="~/r ü"')
    assert store.normalize(cfg.store_path()) == str(tmp_path / "my runs" / "ü.zarr")


# --- 5. names that stay where they belong ----------------------------------------------------


@pytest.mark.parametrize("name", ["/tmp/elsewhere", "../../x", "a/b", ".hidden", "", "-x"])
def test_a_sweep_name_is_a_plain_name(name):
    with pytest.raises(ConfigError, match=r"`sweep.name` must be a plain name"):
        make(f"sweep.name='{name}'")


@pytest.mark.parametrize("key", ["store", "report_dir"])
def test_an_empty_path_is_an_error_not_the_default(key, cli_run, tmp_path):
    out = cli_run("sweep=smoke", "cluster=serial", f"{key}=")
    assert out.returncode == 2 and f"`{key}` must be a path or URL, or null" in out.stderr
    assert not list(tmp_path.iterdir())


# --- 6 and 7. steps no stability bound allows, durations no step budget allows ---------------


def test_a_step_above_rk4_s_stability_bound_is_a_status_not_a_number():
    r = solver.simulate(T=1, method="paper_rk4", dt_free=10, dt_impact=10)
    assert r.status == solver.Status.UNSTABLE and math.isnan(r.pi_imp) and r.n_steps == 0
    # the bound itself: 2.785 l/r on the circuit; a barrier 1000 times stiffer binds dt_impact
    tau = 1.88e-4 / 0.307
    below = solver.simulate(T=0.05, method="paper_rk4", dt_free=2.7 * tau, dt_impact=1e-5)
    above = solver.simulate(T=0.05, method="paper_rk4", dt_free=2.9 * tau, dt_impact=1e-5)
    assert below.status == solver.Status.OK and above.status == solver.Status.UNSTABLE
    batch = solver.simulate_batch(
        {"gap": [0.01, 0.01, 0.01], "k_i": [1e6, 1e9, 1e6]},
        T=0.2,
        method="paper_rk4",
        dt_impact=1e-4,
    )
    assert batch.status.tolist() == [0, int(solver.Status.UNSTABLE), 0]
    assert np.isfinite(batch.pi_imp[[0, 2]]).all() and np.isnan(batch.pi_imp[1])
    alone = solver.simulate(solver.Parameters(gap=0.01), T=0.2, method="paper_rk4", dt_impact=1e-4)
    assert batch.pi_imp[0] == alone.pi_imp  # the other rows are the runs they would be


def test_rk4_s_bound_is_its_stability_polynomial_s_on_each_mode():
    from solver import _stability as s

    rho = s.stable_rho(s.RK4_POLY, np.array([np.pi, np.pi / 2 + 1e-12]))
    np.testing.assert_allclose(rho, [2.785293, 2 * math.sqrt(2)], rtol=1e-6)
    np.testing.assert_allclose(s.stable_rho(s.DOPRI5_POLY, np.pi), [3.306567], rtol=1e-6)
    row = np.array([[getattr(solver.Parameters(), f) for f in solver.FIELDS]])
    lam = np.roots([0.5, 1e3, 1e6])  # m_h lambda^2 + c_i lambda + k_i
    h = s.contact_bound(row)[0]
    growth = np.abs(np.polyval(s.RK4_POLY[::-1], h * lam))
    assert np.all(growth <= 1 + 1e-9)
    assert np.abs(np.polyval(s.RK4_POLY[::-1], 1.01 * h * lam)).max() > 1


@pytest.mark.parametrize(
    "overrides, says",
    [
        (
            ["solver=paper_rk4", "solver.dt_free=10", "solver.dt_impact=10"],
            r"`solver.dt_free` must be at most 1.71 ms, RK4's stability bound on the "
            r"armature circuit \(2.785 l/r, l/r = 612 us\); got 10 s",
        ),
        (
            ["solver=paper_rk4", "solver.dt_impact=3e-3"],
            r"`solver.dt_impact` must be at most RK4's stability bound on the armature",
        ),
        (
            ["solver.T=1e9"],
            r"`solver.T` = 1e\+09 s takes at least 4.94e\+11 steps \(T over 2.02 ms, DOPRI5's "
            r"stability bound on the armature circuit\), above `solver.max_steps` = 1,000,000",
        ),
        (
            ["solver=paper_rk4", "solver.T=1e4"],
            r"`solver.T` = 10000 s takes at least 1e\+08 steps \(T over 100 us, dt_free\)",
        ),
        (
            ["solver.integrator=ark548", "solver.T=1e6"],
            r"takes at least .* steps \(T over .* ms, half the suspension's period\)",
        ),
    ],
)
def test_steps_and_durations_no_run_can_meet_are_refused(overrides, says):
    with pytest.raises(ConfigError, match=says):
        make(*overrides)


def test_the_paper_s_defaults_and_the_main_job_pass_the_step_rules():
    for overrides in ([], ["sweep=robust", "solver=paper_rk4"], ["solver.T=2000"]):
        make(*overrides)


def test_a_case_without_an_answer_says_why(tmp_path, capsys, cli_run):
    out = cli_run("sweep=smoke", "cluster=serial", "report=false", f"store={tmp_path / 'c.zarr'}")
    assert out.returncode == 0, out.stderr
    ds = xr.open_zarr(tmp_path / "c.zarr", consolidated=False).load()
    failed = ds.copy()
    failed["status"] = xr.where(ds["case"] == "ki_ci", int(solver.Status.UNSTABLE), ds["status"])
    for name in ("pi_imp", "pi_elec"):
        failed[name] = ds[name].where(ds["case"] != "ki_ci")
    ROBUST.print_answer(failed)
    said = capsys.readouterr().out
    n = int(ds.sizes["stiffness_ratio"] * ds.sizes["gap"] * ds.sizes["sample"])
    assert re.search(
        rf"ki_ci +no answer: none of its {n} runs ended OK; the commonest status, UNSTABLE "
        rf"\({n} runs\): not run: `dt_free`",
        said,
    ), said
    assert "nan" not in said


def test_tls_is_for_slurm_and_its_directory_must_be_writable(tmp_path):
    with pytest.raises(ConfigError, match=r"`cluster.tls` must be false except with cluster=slurm"):
        make("cluster=local", "cluster.tls=true")
    from pipeline.cluster import ClusterError, slurm_cluster

    blocked = tmp_path / "file"
    blocked.write_text("")
    cfg = make("cluster=slurm", "cluster.tls=true", f"cluster.tls_dir={blocked / 'tls'}")
    with pytest.raises(ClusterError, match=r"`cluster.tls_dir` .* cannot be made"):
        with slurm_cluster(cfg.cluster):
            pass


def test_a_hydra_run_dir_that_cannot_be_made_is_one_error_line(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", "sweep=smoke", "hydra.run.dir=/proc/nonexistent"],
        capture_output=True,
        text=True,
        timeout=scaled(120),
        cwd=tmp_path,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "`hydra.run.dir`: Hydra cannot make its run directory" in errors[0]
