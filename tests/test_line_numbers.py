"""Chen's (2013) worked numbers (Chen 2013, Part II, section 4.2 and Tables 2-4) and the
convention checks that pin eqs 10-13 (conventions.md)."""

import math

import numpy as np
import pytest

from usblcal.correct.course import fit_course
from usblcal.estimate.line import LineMethodEstimator, LineResult, combine_lines, roll_increment
from usblcal.frames import rot_x, rot_y, rot_z

P_TZ = -297.09


def test_eq10_slope_27_65_gives_2_07_deg():
    # Delta alpha = arccot(m_xy) = arctan(dX/dY)
    assert math.degrees(math.atan(1 / 27.65)) == pytest.approx(2.07, abs=0.005)


def test_eq11_slope_minus_0_079_gives_4_52_deg():
    assert math.degrees(-math.atan(-0.079)) == pytest.approx(4.52, abs=0.005)


def test_eq12_worked_example_gives_2_09_deg():
    dg, ratio, clipped = roll_increment(2.15, float("nan"), 8.67, P_TZ, "x")
    assert math.degrees(dg) == pytest.approx(2.09, abs=0.005)
    assert not clipped and ratio == pytest.approx(2.15 / math.hypot(8.67, P_TZ))


def test_course_slope_minus_37_25_gives_358_5_deg():
    n = np.linspace(-300, 300, 101)              # northing increases: travelling north-ish
    e = n / -37.25                               # N = E cot(theta) + b with cot(theta) = -37.25
    B, theta = fit_course(np.column_stack([e, n]))
    assert theta == pytest.approx(358.5, abs=0.05)
    # reversed travel gives the reciprocal course
    _, theta_back = fit_course(np.column_stack([e, n])[::-1])
    assert theta_back == pytest.approx(178.5, abs=0.05)


def test_course_fit_works_for_exact_north_and_east():
    s = np.linspace(0, 100, 11)
    assert fit_course(np.column_stack([0 * s, s]))[1] == pytest.approx(0.0, abs=1e-9)
    assert fit_course(np.column_stack([s, 0 * s]))[1] == pytest.approx(90.0, abs=1e-9)


@pytest.mark.parametrize("g", [-10.0, -2.0, 0.0, 2.1167, 7.0])
@pytest.mark.parametrize("d", [-150.0, -8.67, 8.67, 100.0])
def test_eqs_12_13_are_the_components_of_Ry_transposed(g, d):
    gr = math.radians(g)
    v = rot_y(gr).T @ np.array([-d, 37.0, P_TZ])
    assert v[0] == pytest.approx(-d * math.cos(gr) - P_TZ * math.sin(gr))
    assert v[2] == pytest.approx(-d * math.sin(gr) + P_TZ * math.cos(gr))
    # and each closed form returns g from its own component
    for rf, comp in (("x", v[0]), ("z", v[2])):
        dg, _, clipped = roll_increment(v[0], v[2], d, P_TZ, rf)
        if rf == "z" and abs(d) < 10:
            continue   # two roots within a few degrees of zero: Chen's (2013) ill-conditioning
        assert math.degrees(dg) == pytest.approx(g, abs=1e-9) and not clipped
    dg, _, _ = roll_increment(v[0], v[2], d, P_TZ, "both")
    assert math.degrees(dg) == pytest.approx(g, abs=1e-9)


@pytest.mark.parametrize("b", [-8.0, 4.52, 10.0])
def test_eq11_line_along_y_through_Rx_transposed(b):
    y = np.linspace(-300, 300, 7)
    q = (rot_x(b, degrees=True).T @ np.vstack([0 * y, y, 0 * y])).T
    assert np.polyfit(q[:, 1], q[:, 2], 1)[0] == pytest.approx(-math.tan(math.radians(b)))


@pytest.mark.parametrize("a", [-8.0, 2.07, 10.0])
def test_eq10_line_along_y_through_Rz_transposed(a):
    y = np.linspace(-300, 300, 7)
    q = (rot_z(a, degrees=True).T @ np.vstack([0 * y, y, 0 * y])).T
    assert 1 / np.polyfit(q[:, 1], q[:, 0], 1)[0] == pytest.approx(1 / math.tan(math.radians(a)))


def _lines(rows):
    return [LineResult(line=f"L{i + 1}", alpha_deg=a, beta_deg=b, gamma_deg=g, iterations=4, converged=True,
                       course_deg=0.0, d_m=0.0, P_Tz_m=P_TZ, n_fixes=100, roll_from="x") for i, (a, b, g) in enumerate(rows)]


TABLE3 = [(1.3575, 5.5114, 2.1167), (1.1604, 5.7456, 1.8131), (0.8578, 5.9504, 2.0139), (1.2423, 5.6839, 2.0486),
          (0.5105, 5.5824, 2.0703), (0.8156, 5.2762, 2.0409), (0.8891, 6.0809, 1.5262), (1.0934, 5.4294, 2.1278)]
TABLE4 = [(0.1096, 9.8339, 18.3606), (0.4212, 5.7980, 12.9649), (0.0600, 6.4025, 12.5117), (1.7901, 6.0736, -6.1898),
          (0.0469, 5.9110, 9.3590), (0.2443, 5.7694, 11.6286), (0.4314, 5.1987, 9.0302), (0.7044, 6.2735, 7.8410)]


@pytest.mark.parametrize("table,mean,std", [
    (TABLE3, (0.9908, 5.6575, 1.9697), (0.2742, 0.2667, 0.2040)),
    (TABLE4, (0.4760, 6.4076, 9.4383), (0.5768, 1.4321, 7.1038)),
])
def test_tables_3_and_4_mean_and_sample_std(table, mean, std):
    r = combine_lines(_lines(table), LineMethodEstimator(), (0, 0, P_TZ), (0, 0, 0))
    assert (r.alpha_deg, r.beta_deg, r.gamma_deg) == pytest.approx(mean, abs=6e-5)
    assert (r.alpha_std_deg, r.beta_std_deg, r.gamma_std_deg) == pytest.approx(std, abs=6e-5)
