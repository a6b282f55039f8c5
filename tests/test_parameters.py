"""Parameters: defaults, ratio constructors, and every validation rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

import solver
from solver import Parameters

pytestmark = pytest.mark.kernel_free  # no kernel to wait for (conftest)

POSITIVE = ["nu", "r", "l", "j_m", "k_e", "k_i", "m_c", "m_h", "eccentricity", "k_h1"]
NON_NEGATIVE = ["b_m", "c_pin", "c_ext", "zeta_int", "r_h", "c_i", "gap"]


def test_defaults_are_model_md_section_6_with_section_7_masses():
    p = Parameters()
    assert (p.nu, p.r, p.l, p.j_m, p.b_m, p.k_e) == (
        2.4,
        0.307,
        1.88e-4,
        1.21e-4,
        1.5452e-4,
        0.0533,
    )
    assert (p.c_pin, p.c_ext, p.zeta_int, p.r_h, p.k_i, p.c_i) == (5.0, 5.0, 0.05, 0.30, 1e6, 1e3)
    assert (p.m_c, p.m_h, p.eccentricity, p.gap) == (0.3, 0.5, 0.01, 0.011)
    assert p.k_h1 == pytest.approx(1580 * 0.5)
    assert set(solver.FIELDS) == set(solver.UNITS)


def test_from_ratios_scales_by_the_hammer_mass():
    p = Parameters.from_ratios(stiffness_ratio=957.0, mass_ratio=0.4, m_h=0.5, gap=0.018)
    assert p.k_h1 == pytest.approx(478.5)
    assert p.m_c == pytest.approx(0.2)
    assert p.stiffness_ratio == pytest.approx(957.0)
    assert p.mass_ratio == pytest.approx(0.4)
    assert p.gap == 0.018


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf], ids=["zero", "neg", "nan", "inf"])
def test_positive_fields_reject(name, bad):
    with pytest.raises(ValueError) as err:
        Parameters(**{name: bad})
    msg = str(err.value)
    assert f"`{name}`" in msg and "> 0" in msg and repr(bad) in msg


@pytest.mark.parametrize("name", NON_NEGATIVE)
@pytest.mark.parametrize("bad", [-1e-9, math.nan, -math.inf], ids=["neg", "nan", "-inf"])
def test_non_negative_fields_reject(name, bad):
    with pytest.raises(ValueError) as err:
        Parameters(**{name: bad})
    msg = str(err.value)
    assert f"`{name}`" in msg and ">= 0" in msg and repr(bad) in msg


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_non_negative_fields_accept_zero(name):
    assert getattr(Parameters(**{name: 0.0}), name) == 0.0


def test_non_numbers_are_refused_by_name():
    with pytest.raises(ValueError, match="`gap` must be a real number"):
        Parameters(gap="wide")


def test_the_gap_message_reads_as_the_style_guide_says():
    with pytest.raises(ValueError, match=r"^`gap` must be finite and >= 0 m; got -0.001$"):
        Parameters(gap=-0.001)


@pytest.mark.parametrize("kw", [{"stiffness_ratio": -5.0}, {"mass_ratio": 0.0}])
def test_bad_ratios_are_refused(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        Parameters.from_ratios(**kw)


def test_batch_columns_broadcast_and_name_the_bad_row():
    rows = solver.parameter_rows({"stiffness_ratio": [703.0, 957.0], "gap": 0.01})
    assert rows.shape == (2, len(solver.FIELDS))
    k_h1 = rows[:, solver.FIELDS.index("k_h1")]
    np.testing.assert_allclose(k_h1, [351.5, 478.5])
    with pytest.raises(ValueError, match=r"row 1: `k_i` must be finite and > 0 N/m; got -1.0"):
        solver.parameter_rows({"k_i": [1e6, -1.0]})
    with pytest.raises(ValueError, match="unknown parameter column.*'k_x'"):
        solver.parameter_rows({"k_x": [1.0]})
    with pytest.raises(ValueError, match="either `stiffness_ratio` or `k_h1`"):
        solver.parameter_rows({"stiffness_ratio": [1.0], "k_h1": [1.0]})
    with pytest.raises(ValueError, match="broadcast"):
        solver.parameter_rows({"gap": [0.01, 0.02], "k_i": [1e6, 1e6, 1e6]})
