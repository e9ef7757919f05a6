"""The convention checks of conventions.md, with unit vectors and round trips."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from usblcal.frames import (C_bt2misalignment, C_nb2attitude, attitude2C_nb, georeference, levelled2raw,
                            misalignment2C_bt, predict_fix, raw2levelled, rot_x, rot_y, rot_z, wrap_deg)

E, N, U = np.eye(3)


def test_elementary_rotations_are_active_right_handed():
    assert np.allclose(rot_z(90, degrees=True) @ E, N)   # x -> y, counter-clockwise
    assert np.allclose(rot_x(90, degrees=True) @ N, U)   # y -> z
    assert np.allclose(rot_y(90, degrees=True) @ U, E)   # z -> x


def test_elementary_rotations_match_scipy():
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, 5)
    for ours, ax in ((rot_x, "x"), (rot_y, "y"), (rot_z, "z")):
        assert np.allclose(ours(a), Rotation.from_euler(ax, a[:, None]).as_matrix())


def test_heading_is_clockwise_from_north():
    # heading 90: the bow (body y) points East
    assert np.allclose(attitude2C_nb(90, 0, 0) @ N, E)
    # heading 0: starboard (body x) is East
    assert np.allclose(attitude2C_nb(0, 0, 0) @ E, E)


def test_pitch_bow_up_and_roll_starboard_down():
    assert attitude2C_nb(0, 10, 0)[2] @ N > 0        # bow up: forward axis gains up
    assert attitude2C_nb(0, 0, 10)[2] @ E < 0        # starboard down: starboard axis loses up


def test_C_nb_matches_scipy_intrinsic_sequence():
    rng = np.random.default_rng(2)
    h, p, r = rng.uniform(0, 360, 7), rng.uniform(-20, 20, 7), rng.uniform(-20, 20, 7)
    ref = Rotation.from_euler("ZXY", np.column_stack([-h, p, r]), degrees=True).as_matrix()
    assert np.allclose(attitude2C_nb(h, p, r), ref)


def test_alpha_is_counter_clockwise_and_beta_gamma_have_vessel_signs():
    assert np.allclose(misalignment2C_bt(90, 0, 0) @ E, N)
    assert misalignment2C_bt(0, 10, 0)[2] @ N > 0
    assert misalignment2C_bt(0, 0, 10)[2] @ E < 0


def test_angle_round_trips():
    rng = np.random.default_rng(3)
    a, b, g = rng.uniform(-170, 170, 50), rng.uniform(-80, 80, 50), rng.uniform(-170, 170, 50)
    a2, b2, g2 = C_bt2misalignment(misalignment2C_bt(a, b, g))
    assert np.allclose([a2, b2, g2], [a, b, g])
    h, p, r = rng.uniform(0, 360, 50), rng.uniform(-80, 80, 50), rng.uniform(-170, 170, 50)
    h2, p2, r2 = C_nb2attitude(attitude2C_nb(h, p, r))
    assert np.allclose(wrap_deg(h2 - h), 0, atol=1e-9) and np.allclose([p2, r2], [p, r])


def test_rotations_are_orthonormal_stacks():
    C = attitude2C_nb(np.arange(10) * 37.0, np.arange(10) - 5.0, 2 * np.arange(10) - 9.0)
    assert C.shape == (10, 3, 3)
    assert np.allclose(C @ np.swapaxes(C, 1, 2), np.eye(3))
    assert np.allclose(np.linalg.det(C), 1)


def test_georeference_inverts_predict_fix():
    rng = np.random.default_rng(4)
    n = 20
    p = rng.normal(0, 100, (n, 3))
    C_nb = attitude2C_nb(rng.uniform(0, 360, n), rng.normal(0, 5, n), rng.normal(0, 5, n))
    C_bt = misalignment2C_bt(1.0, 5.0, 2.0)
    T = np.array([10.0, -20.0, -300.0])
    lever = np.array([1.5, -2.0, -6.0])
    r_t = predict_fix(T, p, C_nb, lever, C_bt)
    assert np.allclose(georeference(p, C_nb, r_t, lever, C_bt), T)
    assert np.allclose(np.linalg.norm(r_t, axis=1), np.linalg.norm(T - p - np.einsum("nij,j->ni", C_nb, lever), axis=1))


def test_transponder_below_a_level_ship_is_negative_z():
    r = predict_fix([0, 0, -300], [[0, 0, 0]], attitude2C_nb([123.0], [0.0], [0.0]))
    assert np.allclose(r, [[0, 0, -300]])
    # ship heading east, transponder to the north: it lies to port (negative x)
    r = predict_fix([0, 100, -300], [[0, 0, 0]], attitude2C_nb([90.0], [0.0], [0.0]))
    assert np.allclose(r, [[-100, 0, -300]])


def test_levelling_round_trip_and_sign():
    rng = np.random.default_rng(5)
    r = rng.normal(0, 100, (9, 3))
    p, ro = rng.normal(0, 5, 9), rng.normal(0, 5, 9)
    assert np.allclose(levelled2raw(raw2levelled(r, p, ro), p, ro), r)
    # levelled fix = C_nb with zero heading applied to the raw fix
    assert np.allclose(raw2levelled(r, p, ro), np.einsum("nij,nj->ni", attitude2C_nb(0 * p, p, ro), r))


@pytest.mark.parametrize("a,w", [(190, -170), (-190, 170), (180, 180), (-180, 180), (540, 180), (359.5, -0.5)])
def test_wrap(a, w):
    assert wrap_deg(a) == pytest.approx(w)
