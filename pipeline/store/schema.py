"""What every cube holds: its result and sampled variables (units, long names, fill
values), the coordinates' attributes, the codecs (each chunk compressed, then checksummed)
and the root attributes (``provenance``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import solver

from .. import provenance as prov
from ..config import Config
from .base import FAMILY, StoreError, check_layout, root_attrs


def format_of(kind: str) -> str:
    """The ``format`` attribute of a cube of the study ``kind``: its version is the kind's
    configuration class's ``FORMAT`` (``config.SweepConf``'s for a kind it does not know)."""
    from ..config import SweepConf, sweeps

    return f"{FAMILY} v{sweeps().get(kind, SweepConf).FORMAT}: {kind}"


@dataclass(frozen=True)
class Variable:
    name: str
    dtype: str
    fill: Any
    units: str
    long_name: str


RESULTS = (
    Variable("pi_imp", "float64", np.nan, "W", "sum of the impacts' mean powers (pi_imp)"),
    Variable("pi_elec", "float64", np.nan, "W", "mean electric power (pi_elec)"),
    Variable("n_imp", "int32", -1, "1", "number of impacts"),
    Variable("n_slide", "int32", -1, "1", "number of sliding phases"),
    Variable("slide_time", "float64", np.nan, "s", "time spent sliding"),
    Variable("max_penetration", "float64", np.nan, "m", "largest penetration into the barrier"),
    Variable("n_steps", "int32", -1, "1", "integrator steps attempted"),
    Variable("status", "int8", -1, "1", "run status (solver.Status; -1 not run)"),
)
assert tuple(v.name for v in RESULTS) == solver.METRICS, "one variable per solver metric"


# The sampled inputs' long names; any other field's is its solver.Parameters name
_SAMPLED_NAMES = {
    "k_h1": "hammer suspension stiffness K_h1",
    "k_i": "barrier stiffness K_i",
    "c_i": "barrier damping C_i",
    "r": "armature resistance R",
    "k_e": "motor constant K_e",
    "c_ext": "cart-rail viscous friction c_ext",
    "m_h": "hammer mass m_h",
    "m_c": "cart mass m_c",
}


def sampled_variable(name: str) -> Variable:
    """The stored sampled input ``name`` (a ``solver.Parameters`` field), in its SI unit."""
    long = _SAMPLED_NAMES.get(name, name)
    return Variable(name, "float64", np.nan, solver.UNITS[name], f"sampled {long}")


def sampled_variables(names) -> tuple[Variable, ...]:
    return tuple(sampled_variable(n) for n in names)


SAMPLED = sampled_variables(("k_h1", "k_i", "c_i"))  # the paper's


def case_coords(cases, fields) -> dict[str, tuple[Any, dict[str, str]]]:
    """The coordinates along the case axis that say each case's law of each sampled field:
    ``cov_<field>`` (0: at its nominal value) and ``law_<field>``."""
    out: dict[str, tuple[Any, dict[str, str]]] = {}
    for f in fields:
        out[f"cov_{f}"] = (
            [float(u.law(f).cov) for _, u in cases],
            {"units": "1", "long_name": f"coefficient of variation of {f} (0: its nominal)"},
        )
        out[f"law_{f}"] = (  # Zarr v3 variable-length UTF-8, as the case names
            np.asarray([u.law(f).law if u.law(f).random else "constant" for _, u in cases], object),
            {"long_name": f"law of {f} (docs/MODEL.md section 7)"},
        )
    return out


COORD_ATTRS = {
    "case": ("1", "uncertainty case (docs/MODEL.md section 7)"),
    "stiffness_ratio": ("rad^2/s^2", "k_h1 / m_h (design)"),
    "gap": ("m", "barrier gap g (design)"),
    "sample": ("1", "Monte Carlo sample"),
    "column": ("1", "column of the radial design: A, B, or A with one input's column from B"),
    "mass_ratio": ("1", "m_c / m_h"),
    "eccentricity": ("m", "pin eccentricity Delta"),
}


def check_format(url: str, kind: str) -> None:
    """Raise ``StoreError`` unless the cube at ``url`` is of this pipeline's format for a
    study of ``kind`` (read-only: before a report)."""
    attrs = root_attrs(url)
    have = attrs.get("format")
    if have != format_of(kind):
        raise StoreError(
            f"`store` {url!r} is a cube of an earlier format or of another kind ({have!r}; "
            f"this pipeline reads {format_of(kind)!r}); report it with the version that made "
            "it, or compute it anew with overwrite=true"
        )
    check_layout(url, attrs)


def variable_attrs(v: Variable) -> dict[str, Any]:
    """A result variable's attributes: units, long name, and the status's flags."""
    attrs: dict[str, Any] = {"units": v.units, "long_name": v.long_name}
    if v.name == "status":
        attrs["flag_values"] = [-1] + [int(s) for s in solver.Status]
        attrs["flag_meanings"] = "not_run " + " ".join(s.name.lower() for s in solver.Status)
    return attrs


def provenance(cfg: Config) -> dict[str, Any]:
    """The root attributes of every cube (``provenance.attributes``), its format naming
    its kind."""
    return prov.attributes(cfg, format_of(cfg.sweep.kind))


def _codecs() -> list[Any]:
    """Each chunk compressed, then checksummed: a chunk damaged in place fails when read."""
    from zarr.codecs import Crc32cCodec, ZstdCodec

    return [ZstdCodec(), Crc32cCodec()]
