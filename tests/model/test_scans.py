"""Hopf scans of the engine over hot-end temperature, load damping and rod diameter."""

import math

import pytest

from fpse_lab.model import linear, scans


def test_config1_has_a_load_damping_hopf_point(params):
    p = params("config1")
    scan = scans.load_damping_scan(p)
    (c,) = scan.crossings
    assert c.mode == "piston" and c.onset == "below" and 0 < c.value < 1e-3
    assert linear.growth_rate(scan.make(c.value * 1.1)) < 0 < linear.growth_rate(scan.make(c.value * 0.9))
    assert scan.intervals == ((0.0, c.value),)


def test_config2_cannot_start_at_any_hot_end_temperature(params):
    # NOTES.md: the displacer's gas drive over its loss stays below 1/2 (1 - T_k/T_h) < 1.
    p = params("config2")
    scan = scans.hot_temperature_scan(p, n=80)
    assert scan.crossings == () and scan.intervals == ()
    assert scans.onset_temperature(scan, 1073.15) is None
    top = scan.make(scan.values[-1])
    d = next(m for m in linear.modes(top) if m.name == "displacer")
    assert 0 < d.budget["gas_drive"] / -d.budget["own_losses"] < 0.5 * (1 - p.t_k / top.t_h)


def test_a_rod_gives_an_onset_temperature(params):
    # A 0.2 mm displacer rod couples the displacer to the piston's pressure swing: a Hopf point in T_h.
    p = params("config2", a_r=math.pi * 0.0002**2 / 4)
    scan = scans.hot_temperature_scan(p, n=120)
    c = scan.first("above")
    assert c.mode == "displacer" and 400 < c.value < 500
    assert linear.growth_rate(p.with_hot_temperature(c.value - 2)) < 0 < linear.growth_rate(p.with_hot_temperature(c.value + 2))
    assert scans.onset_temperature(scan, 1073.15) == pytest.approx(c.value)
    assert scans.onset_temperature(scan, c.value - 1.0) is None  # beyond the limit: no onset
    rod = scans.rod_diameter_scan(params("config2"), n=60).first("above")
    assert 0.1e-3 < rod.value < 0.2e-3  # config2 at 588 K needs a rod of about 0.16 mm


def test_static_instability_of_a_negative_spring(params):
    # Enough negative extra stiffness makes the piston's total stiffness negative at low T_h.
    p = params("config1", phi=0.295, k_x=-115.1)
    s = scans.static_instability(p, n=80)
    assert s is not None and s.unstable_at_lowest and not s.unstable_at_highest
    (edge,) = s.edges_k
    assert 400 < edge < 470
    assert scans.static_instability(params("config2"), n=40) is None
