"""Sobol indices of the uncertain inputs (docs/MODEL.md section 7): which uncertainty
matters, at one design per case (by default the case's robust optimum, from the adaptive
study's cube)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ... import store
from ...config import Config, ConfigError
from ...plan import Plan
from ..blocks import GridStudy
from .conf import SobolSweep
from .plan import sobol_plan

RESULTS_DIR = Path("results")  # where the main job's cube is, by default


class SobolStudy(GridStudy):
    conf = SobolSweep

    def plan(self, sweep: SobolSweep) -> Plan:
        if missing := sweep.missing_designs():
            raise ConfigError(
                f"`sweep.designs` must give a design for {', '.join(missing)} (or leave it "
                "to the adaptive cube of the main job)"
            )
        return sobol_plan(sweep)  # what it computes is decided there (the code version)

    def run(self, cfg: Config) -> int:
        return super().run(with_designs(cfg))

    def print_answer(self, ds) -> None:
        from ...analysis import sobol_indices

        idx = sobol_indices(ds)
        print(
            "Sobol indices (first order S1 and total ST, each with its 95% interval over "
            f"{int(idx['n_replicates'].max())} replicates):"
        )
        for case in idx["case"].values:
            k, g = (float(ds[c].sel(case=case)) for c in ("stiffness_ratio", "gap"))
            print(f"  {case} at ({k:g}, {g:g}):")
            for out in idx["output"].values:
                for f in idx["input"].values:
                    s = idx.sel(case=case, output=out, input=f)
                    if not bool(s["drawn"]):
                        continue
                    print(
                        f"    {out:<8} {f:<6} S1 {float(s.S1):6.3f} [{float(s.S1_lo):6.3f}, "
                        f"{float(s.S1_hi):6.3f}]  ST {float(s.ST):6.3f} "
                        f"[{float(s.ST_lo):6.3f}, {float(s.ST_hi):6.3f}]"
                    )

    def report(self, url: str, outdir: Path) -> Path:
        from . import report as sobol

        return sobol.write(url, outdir)


def _same_case(recorded: dict, sweep: SobolSweep, case: str) -> bool:
    laws = sweep.case_table[case]
    return recorded.get(case) == {f: dataclasses.asdict(laws.law(f)) for f in laws.uncertain}


def optima_from(url: str, sweep: SobolSweep, mine: dict | None) -> dict[str, list[float]]:
    """The answers the cube at ``url`` records (an adaptive study's) for the cases it has
    with the same laws (and, given ``mine``, a result configuration, the same solver
    settings and physical parameters)."""
    meta = store.cube_meta(url)
    rc = meta.result_config
    if not meta.optimum:
        return {}
    if mine is not None and (
        rc["solver"] != mine["solver"] or rc["sweep"]["fixed"] != mine["sweep"]["fixed"]
    ):
        return {}
    return {
        c: list(design)
        for c, design in meta.designs().items()
        if c in sweep.selected and _same_case(rc["sweep"]["cases"], sweep, c)
    }


def with_designs(cfg: Config) -> Config:
    """The configuration with a design for every case: those given, then each missing
    case's answer in ``sweep.optimum_from`` or, without it, in the newest finished adaptive
    cube in results/ made with the same solver settings and the case's laws."""
    from ...provenance import result_config

    sweep = cfg.sweep
    missing = sweep.missing_designs()
    if not missing:
        return cfg
    found: dict[str, list[float]] = {}
    if sweep.optimum_from:
        url = store.normalize(sweep.optimum_from)
        if not store.exists(url):
            raise ConfigError(f"`sweep.optimum_from` {url!r} does not exist")
        try:
            found = optima_from(url, sweep, None)
        except (KeyError, ValueError) as exc:
            raise ConfigError(
                f"`sweep.optimum_from` {url!r} is not an adaptive cube with answers ({exc})"
            ) from None
        where = f"sweep.optimum_from ({url})"
    else:
        mine = result_config(cfg)
        cubes = sorted(RESULTS_DIR.glob("adaptive*.zarr"), key=lambda p: p.stat().st_mtime)
        for cand in reversed(cubes):
            try:
                for c, d in optima_from(str(cand), sweep, mine).items():
                    found.setdefault(c, d)
            except Exception:  # noqa: BLE001 - not a cube, or an unfinished one
                continue
        where = (
            f"a finished adaptive cube in {RESULTS_DIR}/ with the same solver settings and "
            "parameters"
        )
    still = [c for c in missing if c not in found]
    if still:
        raise ConfigError(
            f"`sweep.designs` must give a design [k_h1/m_h, g] for {', '.join(still)}: none "
            f"was found in {where} (run the main job first, `python -m pipeline`, or set "
            f"sweep.designs.{still[0]}=[1580,0.011])"
        )
    designs = {**{c: found[c] for c in missing}, **sweep.designs}
    print(
        "designs: "
        + "; ".join(f"{c} ({designs[c][0]:g}, {designs[c][1]:g})" for c in sweep.selected)
        + f" (the optima of {', '.join(missing)} from {where})"
    )
    return dataclasses.replace(cfg, sweep=dataclasses.replace(sweep, designs=designs))


SOBOL = SobolStudy()
