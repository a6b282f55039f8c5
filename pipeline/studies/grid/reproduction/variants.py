"""What the reproduction runs: the model variants (docs/MODEL.md section 3), its two studies
with what makes each the paper's method, and the RK4 comparison's reduced studies."""

from __future__ import annotations

from dataclasses import dataclass

from .measures import VariantInfo as Variant

VARIANTS = (
    Variant("corrected", "corrected", ()),
    Variant("printed_rail", "printed rail friction", ("model.rail_friction=printed",)),
    Variant("printed_velocity", "printed contact velocity", ("model.contact_velocity=printed",)),
    Variant(
        "both_printed",
        "both printed",
        ("model.rail_friction=printed", "model.contact_velocity=printed"),
    ),
    Variant("position", "position-form impact power", ("solver.impact_power=position",)),
    Variant("barrier_force", "barrier-force impact power", ("solver.impact_power=barrier_force",)),
    Variant("paper_printed", "every printed form", ("model=paper_printed",)),
)
BY_NAME = {v.name: v for v in VARIANTS}
RK4_SAMPLES = 20  # the RK4 robust study's samples per case (the event cubes' first 20)


@dataclass(frozen=True)
class Study:
    """One of the reproduction's two studies: its place in a ``measures.Pair``, the
    pipeline's sweep (``conf/sweep/<sweep>.yaml``), the overrides that make it the paper's
    method, and the RK4 comparison's reduction of it (a full RK4 study would take 40x the
    event method's time)."""

    field: str
    sweep: str
    paper_method: tuple[str, ...]
    rk4_reduced: tuple[str, ...]


STUDIES = (
    Study("sensitivity", "sensitivity", (), ("sweep.mass_ratio=[0.4]",)),
    # the paper's robust study draws plain Monte Carlo samples (the pipeline's default: RQMC)
    Study("robust", "robust", ("sweep.sampling=mc",), (f"sweep.samples={RK4_SAMPLES}",)),
)
