"""The reproduction (``sweep=reproduction``, pipeline/studies/grid/reproduction/, and its
front end scripts/reproduce_paper.py): tiny studies through the real pipeline under two
variants and the RK4 scheme, the document and its figures, the reuse of finished stores,
the same record from the command and the script, and the main report's explanations from
it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.studies.grid.reproduction import measures as R
from pipeline.studies.grid.reproduction import report as D

ROOT = Path(__file__).resolve().parents[1]
TINY = [
    "--variants",
    "corrected,printed_rail",
    "--override",
    "solver.T=0.3",
    "--override",
    "cluster=serial",
    "--sensitivity-override",
    "sweep.mass_ratio=[0.4,1.0]",
    "--sensitivity-override",
    "sweep.stiffness_ratio=[1250,1580,1950]",
    "--sensitivity-override",
    "sweep.gap=[0.008,0.011,0.013]",
    "--sensitivity-override",
    "sweep.eccentricity.start=0.01",
    "--sensitivity-override",
    "sweep.eccentricity.num=2",
    "--sensitivity-override",
    "sweep.chunks.stiffness_ratio=3",
    "--sensitivity-override",
    "sweep.chunks.gap=3",
    "--sensitivity-override",
    "sweep.chunks.eccentricity=2",
    "--robust-override",
    "sweep.stiffness_ratio=[957,1580,1950,2360]",
    "--robust-override",
    "sweep.gap=[0.008,0.011,0.018]",
    "--robust-override",
    "sweep.samples=4",
    "--robust-override",
    "sweep.chunks.gap=3",
    "--robust-override",
    "sweep.chunks.sample=4",
]


def _reproduce(results: Path, *extra: str) -> subprocess.CompletedProcess:
    """The front end: scripts/reproduce_paper.py with TINY's flags."""
    return subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "reproduce_paper.py"),
            "--results",
            str(results),
            *TINY,
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )


def _hydra_list(values: list[str]) -> str:
    return "[" + ",".join(f'"{v}"' for v in values) + "]"


def tiny_overrides(results: Path) -> list[str]:
    """TINY as the overrides of ``python -m pipeline sweep=reproduction``."""
    flags: dict[str, list[str]] = {}
    for flag, value in zip(TINY[::2], TINY[1::2], strict=True):
        flags.setdefault(flag, []).append(value)
    every = flags["--override"]
    return [
        "sweep=reproduction",
        f"sweep.results={results}",
        f"sweep.variants=[{flags['--variants'][0]}]",
        *(o for o in every if o.startswith("cluster=")),
        f"sweep.overrides={_hydra_list([o for o in every if not o.startswith('cluster=')])}",
        f"sweep.study_overrides.sensitivity={_hydra_list(flags['--sensitivity-override'])}",
        f"sweep.study_overrides.robust={_hydra_list(flags['--robust-override'])}",
    ]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """The reproduction study as the pipeline's own command runs it."""
    results = tmp_path_factory.mktemp("repro")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            *tiny_overrides(results),
            f"hydra.run.dir={results / 'hydra'}",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return results, out


def test_the_reproduction_writes_every_published_number_with_its_measurement(reproduced):
    results, out = reproduced
    md = (results / "reproduction" / "reproduction.md").read_text()
    found = R.Reproduction.from_json((results / R.JSON_NAME).read_text())
    assert R.Reproduction.from_json(found.to_json()) == found  # the record round-trips
    for row in (
        "sensitivity maximum π_imp",
        "its location",
        "its π_elec",
        *(f"robust optimum, {c}" for c in R.PAPER_OPTIMUM),
        *D.CLAIMS.values(),
    ):
        assert f"| {row}" in md, row
    # a verdict per published number, under its variant, and a bottom line counting them
    assert "## The bottom line" in md and "| closest | verdict |" in md
    section = md.split("## The table")[1].split("\n## ")[0]
    table = [x for x in section.splitlines() if x.startswith("| ") and "---" not in x][1:]
    verdicts = D.verdicts(found)
    assert len(table) == len(verdicts) == 12
    for line in table:
        title, last = line.split(" | ")[0][2:], line.rstrip(" |").split(" | ")[-1]
        assert last == verdicts[title].text(found.labels)
        assert last.split(":")[0] in ("reproduced", "differs", "not reproduced"), line
    words = [v.word for v in verdicts.values()]
    assert f"Of the 12 published numbers and claims, {words.count('reproduced')} reproduced" in md
    why = D.explanations(found)
    assert set(why) == {
        D.SENS_ROW,
        *(D.optimum_row(c) for c in R.PAPER_OPTIMUM),
        *D.CLAIMS.values(),
        "rk4",
    }
    for title, text in why.items():
        assert any(ch.isdigit() for ch in text), title  # every sentence has its number
        assert text in md
    assert found.closest["sensitivity"] in ("corrected", "printed_rail")
    assert found.rk4.variant in ("corrected", "printed_rail")
    for name in ("repro_fig3_planes", "repro_cost_maps", "repro_sensitivity_maxima"):
        png = results / "reproduction" / f"{name}.png"
        assert png.stat().st_size > 10_000 and f"({name}.png)" in md
    assert str(results) not in md  # store names only: the document can be committed
    # the measured values are the cubes': the corrected sensitivity maximum, recomputed
    import xarray as xr

    stores = found.measured["corrected"].stores
    ds = xr.open_zarr(results / stores.sensitivity)
    assert found.measured["corrected"].sensitivity.max["pi_imp"] == pytest.approx(
        float(ds["pi_imp"].where(ds["status"] == 0).max())
    )


def test_the_script_runs_the_same_study_and_reuses_every_finished_store(reproduced):
    results, first = reproduced
    log = results / "reproduction-runs.log"
    before = log.read_text()
    md = results / "reproduction" / "reproduction.md"
    written = md.read_text()
    again = _reproduce(results)  # the front end's flags: the same configurations
    assert again.returncode == 0, again.stderr
    new = log.read_text()[len(before) :]
    assert new.count("$ python -m pipeline sweep=") == 6  # 2 variants x 2 studies + 2 RK4
    assert "computing" not in new.replace("computing 0 blocks", "")
    assert new.count("blocks done") == 6
    assert md.read_text() == written  # the same record, value for value
    digest = first.stdout.strip().splitlines()[-1].split("(")[1].split(")")[0]
    assert f"({digest})" in again.stdout


def test_the_main_report_explains_each_row_from_the_reproduction_beside_it(
    reproduced, tmp_path, cli_run
):
    results, _ = reproduced
    found = R.Reproduction.from_json((results / R.JSON_NAME).read_text())
    cube = results / found.measured["corrected"].stores.robust

    def report(store: Path) -> str:
        out = cli_run("action=report", f"store={store}", f"report_dir={tmp_path / store.stem}")
        assert out.returncode == 0, out.stderr
        text = (tmp_path / store.stem / "report.md").read_text()
        return text[text.index("## Beside the paper") :].split("\n## ")[0]

    beside = report(cube)
    for case in R.PAPER_OPTIMUM:
        assert D.explanations(found)[D.optimum_row(case)] in beside
    alone = tmp_path / "alone" / cube.name
    shutil.copytree(cube, alone)  # the same cube with no reproduction beside it ...
    (alone.parent / R.JSON_NAME).write_text('{"measured": {"x": ')  # ... but a damaged one
    text = report(alone)
    assert "no reproduction has been run" in text and "Closest:" not in text
    assert "python -m pipeline sweep=reproduction" in text
    assert text.count("not measured") == 1  # said once, not in every row


def test_bad_arguments_fail_clearly(tmp_path):
    out = _reproduce(tmp_path, "--variants", "corrected,sticky")
    assert out.returncode == 2
    assert "`sweep.variants` must be one of corrected, printed_rail" in out.stderr
    assert "got 'sticky'" in out.stderr
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "reproduce_paper.py"),
            "--results",
            str(tmp_path),
            "--analyse-only",
            "--no-rk4",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and "no store for corrected sensitivity" in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reproduction"]  # no store made


@pytest.mark.parametrize(
    "overrides, says",
    [
        (["store=x.zarr"], "`store`: sweep=reproduction writes no cube of its own"),
        (["action=export"], "`action`: sweep=reproduction writes no cube to export"),
        (["solver.T=5"], "`solver`: sweep=reproduction sets each variant's model"),
        (['sweep.overrides=["cluster=serial"]'], "the command's own cluster"),
        (['sweep.overrides=["solver=paper_rk4"]'], "the variant chooses each study's sweep"),
        (["sweep.overrides=[solver.T]"], "a list of KEY=VALUE overrides"),
        (["sweep.variants=[printed_rail]"], "a list that holds corrected"),
        (['sweep.study_overrides.robust=["sweep.nonsense=1"]'], "the robust study's overrides"),
    ],
)
def test_the_reproduction_study_refuses_what_it_cannot_do_in_one_line(
    overrides, says, tmp_path, cli_run
):
    out = cli_run("sweep=reproduction", f"sweep.results={tmp_path / 'r'}", *overrides)
    assert out.returncode == 2, out.stdout + out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("error: ") and says in line, line
    assert not (tmp_path / "r").exists()  # nothing run, nothing made


def test_rank_statistics():
    x = np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0], [1.0, 1.0, 1.0], [1.0, np.nan, 2.0]])
    rho = R._spearman_lines(x, axis=1)
    assert rho[0] == pytest.approx(1.0) and rho[1] == pytest.approx(-1.0)
    assert np.isnan(rho[2]) and np.isnan(rho[3])
    # ties (pi_imp is exactly 0 wherever nothing impacts) take their mean rank, as SciPy's
    from scipy.stats import spearmanr

    tied = np.random.default_rng(1).integers(0, 4, size=(40, 12)).astype(float)
    tied[0] = [0.0] * 11 + [5.0]
    want = [spearmanr(np.arange(12), row).statistic for row in tied]
    np.testing.assert_allclose(R._spearman_lines(tied, axis=1), want, atol=1e-12)
    a = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]])
    assert sorted(R._local_maxima(a)) == [(0, 0), (2, 2)]
    assert R._local_maxima(np.array([[1.0, 2.0], [3.0, 4.0]])) == [(1, 1)]
    assert R._rank_in(np.array([3.0, 1.0, np.nan, 2.0]), 3) == (2, 3)


def test_a_stopped_reproduction_says_so_and_keeps_its_blocks(tmp_path):
    """Ctrl-C in the middle of a study: exit 130 with one line, the study named as stopped,
    and the blocks it finished kept in its store (the same command resumes them)."""
    import signal
    import time

    from pipeline import store

    results = tmp_path / "r"
    cmd = [
        sys.executable,
        "-m",
        "pipeline",
        "sweep=reproduction",
        "cluster=serial",
        f"sweep.results={results}",
        "sweep.rk4=false",
        "sweep.variants=[corrected]",
        f"hydra.run.dir={tmp_path / 'h'}",
    ]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as p:
        log = results / "reproduction-runs.log"
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and "computing 50 blocks" not in (
            log.read_text() if log.exists() else ""
        ):
            time.sleep(0.2)
        time.sleep(4)  # some blocks done
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
    assert p.returncode == 130, out + err
    assert err.strip().splitlines()[-1] == (
        "interrupted: every finished block is kept; the same command resumes"
    )
    (line,) = [x for x in out.splitlines() if "stopped after" in x]
    name = line.split()[-1]
    done = store.done_flags(str(results / name))
    assert 0 < int(done.sum()) < len(done)


@pytest.mark.parametrize(
    "ours, word",
    [
        (5690 * 1.09, "reproduced"),
        (5690 * 0.91, "reproduced"),
        (5690 * 1.2, "differs"),
        (5690 * 0.6, "differs"),
        (5690 * 0.4, "not reproduced"),
        (5690 * 1.6, "not reproduced"),
    ],
)
def test_a_published_value_has_its_verdict_by_the_stated_tolerance(ours, word):
    v = D._value_verdict(ours, 5690.0, "printed_rail")
    assert v.word == word and v.text({"printed_rail": "printed rail friction"}).startswith(word)
    assert "(printed rail friction)" in v.text({"printed_rail": "printed rail friction"})


def test_check_says_whether_the_run_of_record_is_at_todays_code(tmp_path):
    from pipeline.provenance import code_version

    def check(version: str) -> subprocess.CompletedProcess:
        record = tmp_path / "reproduction.md"
        record.write_text(f"... Code version of the cubes: `{version}`.\n")
        return subprocess.run(
            [
                sys.executable,
                str(ROOT / "scripts" / "reproduce_paper.py"),
                "--check",
                "--record",
                str(record),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )

    today = check(code_version())
    assert today.returncode == 0 and "at today's code version" in today.stdout
    old = check("0.1.0+000000000000 pipeline+000000000000")
    assert old.returncode == 1 and f"today's is {code_version()}" in old.stdout


def test_a_results_directory_that_cannot_be_made_is_one_line(tmp_path, cli_run):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    out = cli_run("sweep=reproduction", f"sweep.results={blocker}", "sweep.rk4=false")
    assert out.returncode == 2
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("error: `sweep.results`") and "cannot be made" in line
    assert blocker.read_text() == "not a directory"  # left as it was


def test_each_study_takes_the_commands_overwrite_and_cluster(tmp_path):
    """overwrite=true recomputes every study's store (a damaged one says to use it)."""
    from pathlib import Path as P

    from pipeline.config import compose
    from pipeline.studies.grid.reproduction.study import Reproducing
    from pipeline.studies.grid.reproduction.variants import STUDIES

    cfg = compose(["sweep=reproduction", "overwrite=true", "cluster=serial"])
    sub = Reproducing(cfg, P(tmp_path), P(tmp_path) / "out").configured(STUDIES[0], ())
    assert sub.overwrite and sub.cluster.kind == "serial" and not sub.report
    assert P(str(sub.store)).parent == P(tmp_path)


def test_the_solver_refusal_shows_an_override_hydra_reads(cli_run, tmp_path):
    out = cli_run("sweep=reproduction", "solver.T=5", f"sweep.results={tmp_path}")
    assert out.returncode == 2
    assert """'sweep.overrides=["solver.T=5"]'""" in out.stderr
    model = cli_run("sweep=reproduction", "model=paper_printed", f"sweep.results={tmp_path}")
    assert model.returncode == 2 and model.stderr.startswith("error: `model`")
