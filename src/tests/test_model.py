"""sdfc.model: eq. (7) M_k, eq. (8) G_k, section 4.1 normalisation, Table 5 maxima."""
import importlib.util
import math
import pathlib

import numpy as np
import pinocchio as pin
import pytest

from sdfc import description, model, urdf
from sdfc.errors import ModelError

_spec = importlib.util.spec_from_file_location("_urdf_cases", pathlib.Path(__file__).with_name("test_urdf.py"))
_urdf_cases = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_urdf_cases)
SYNTHETIC_URDF, model_q = _urdf_cases.SYNTHETIC_URDF, _urdf_cases.model_q

JOINTS = description.JOINTS


@pytest.fixture(scope="module")
def chain():
    return urdf.load_chain(description.urdf_path())


@pytest.fixture(scope="module")
def maxima(chain):
    return model.table5_maxima(chain, description.load_work_ranges())


@pytest.fixture(scope="module")
def table5():
    return description.load_table5()


def _random_poses(n, seed):
    ranges = description.load_work_ranges()
    lo = np.array([ranges[j][0] for j in JOINTS])
    hi = np.array([ranges[j][1] for j in JOINTS])
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 7))


def _pinocchio_mk_gk(pmodel, q, g_hat=(0.0, 0.0, -1.0)):
    """Eq. (7), (8) from Pinocchio's own kinematics: joint placements oMi, world axes from the
    joint Jacobian, body centres from each body's inertia lever, subtree CoMs for G_k."""
    data = pmodel.createData()
    pin.forwardKinematics(pmodel, data, q)
    pin.computeJointJacobians(pmodel, data, q)
    pin.centerOfMass(pmodel, data, q, True)
    g = np.array(g_hat)
    n = pmodel.njoints - 1
    M, G = [], []
    for k in range(1, n + 1):
        p_k = data.oMi[k].translation
        jac = pin.getJointJacobian(pmodel, data, k, pin.ReferenceFrame.WORLD)
        col = pmodel.joints[k].idx_v
        e_k = jac[3:, col] / np.linalg.norm(jac[3:, col])
        mk = 0.0
        for i in range(k, n + 1):
            c_i = data.oMi[i].act(pmodel.inertias[i].lever)
            mk += pmodel.inertias[i].mass * np.sum(np.cross(c_i - p_k, e_k) ** 2)
        M.append(mk)
        com_k = data.oMi[k].act(data.com[k])  # Pinocchio 4 keeps subtree CoMs in the joint's frame
        G.append(float(np.dot(np.cross(com_k - p_k, data.mass[k] * g), e_k)))
    return np.array(M), np.array(G)


# --- Table 5 ------------------------------------------------------------------------------

@pytest.mark.parametrize("joint", ["J1", "J2", "J3", "J4", "J6"])
def test_table5_maxima_reproduce_the_paper_within_2_percent(maxima, table5, joint):
    ours, printed = maxima[joint], table5[joint]
    assert ours["M_k_max"] == pytest.approx(printed["M_k_max"], rel=0.02)
    if printed["G_k_max"] == 0.0:
        assert ours["G_k_max"] < 1e-12  # J1: vertical axis, no gravity torque
    else:
        assert ours["G_k_max"] == pytest.approx(printed["G_k_max"], rel=0.02)


def test_j7_has_neither_inertia_nor_gravity_torque(maxima):
    # Link 7 is the 1 g flange stand-in on J7's axis: nothing to move about J7.
    assert maxima["J7"]["M_k_max"] < 1e-12 and maxima["J7"]["G_k_max"] < 1e-12


def test_j5_and_j6_maxima_are_the_closed_form_ones(chain, maxima):
    """Only J6 (and J7, which carries no offset mass) move mass relative to J5's axis, so
    M_5 = m_6 d_6^2 + m_7 d_7^2 and G_5 = m_6 d_6 + m_7 d_7 with J6 at 90 deg: d_6 = 15 + 70.5 mm,
    d_7 = 15 + 110.7 mm (J6's X offset adds to the lever). J6: d = 70.5 mm, 110.7 mm."""
    m6, m7 = chain.link("link6").inertial.mass, chain.link("link7").inertial.mass
    d6, d7 = 0.015 + 0.0705, 0.015 + 0.1107
    assert maxima["J5"]["M_k_max"] == pytest.approx(m6 * d6 ** 2 + m7 * d7 ** 2, rel=1e-9)
    assert maxima["J5"]["G_k_max"] == pytest.approx(m6 * d6 + m7 * d7, rel=1e-9)
    assert abs(maxima["J5"]["M_k_pose"][5]) == pytest.approx(math.pi / 2, abs=1e-6)
    assert maxima["J6"]["M_k_max"] == pytest.approx(m6 * 0.0705 ** 2 + m7 * 0.1107 ** 2, rel=1e-9)
    assert maxima["J6"]["G_k_max"] == pytest.approx(m6 * 0.0705 + m7 * 0.1107, rel=1e-9)


def test_maxima_poses_lie_in_the_work_ranges_and_reach_the_maxima(chain, maxima):
    ranges = description.load_work_ranges()
    for k, j in enumerate(JOINTS):
        for kind in ("M", "G"):
            pose = maxima[j][f"{kind}_k_pose"]
            for name, v in zip(JOINTS, pose):
                assert ranges[name][0] <= v <= ranges[name][1]
            M, G = model.mk_gk(chain, pose)
            value = M[k] if kind == "M" else abs(G[k])
            assert value == pytest.approx(maxima[j][f"{kind}_k_max"], rel=1e-12, abs=1e-15)


def test_no_random_pose_in_the_work_ranges_exceeds_the_maxima(chain, maxima):
    M, G = model.mk_gk_batch(chain, _random_poses(5000, seed=11))
    for k, j in enumerate(JOINTS):
        assert M[:, k].max() <= maxima[j]["M_k_max"] * (1 + 1e-9) + 1e-15
        assert np.abs(G[:, k]).max() <= maxima[j]["G_k_max"] * (1 + 1e-9) + 1e-15


def test_normalised_values_at_the_maximising_pose_are_100(chain, maxima):
    """With P = 100 / max (how Table 5 derives P_M, P_G), every joint that has a maximum
    normalises to +-100 at its maximising pose, and never beyond at random poses."""
    P = model.normalisers_from_maxima(maxima)
    P_M = [P[j][0] for j in JOINTS]
    P_G = [P[j][1] for j in JOINTS]
    for k, j in enumerate(JOINTS):
        M, _ = model.mk_gk(chain, maxima[j]["M_k_pose"])
        _, G = model.mk_gk(chain, maxima[j]["G_k_pose"])
        expect_m = 100 if maxima[j]["M_k_max"] > 1e-12 else 0
        expect_g = 100 if maxima[j]["G_k_max"] > 1e-12 else 0
        assert model.normalise(M, P_M)[k] == expect_m
        assert abs(model.normalise(G, P_G)[k]) == expect_g


def test_printed_normalisers_give_at_least_98_at_our_maxima(chain, maxima):
    """With Table 5's printed P_M, P_G (normalisers.yaml) our maxima normalise to 98..100
    for J1-J4 and J6 (the 2 % agreement), exactly 100 where we agree within 0.5 %."""
    printed = description.load_normalisers()
    table5 = description.load_table5()
    for k, j in enumerate(["J1", "J2", "J3", "J4", "J6"]):
        k = JOINTS.index(j)
        for kind, col in (("M", 0), ("G", 1)):
            if printed[j][col] == 0.0:
                continue
            pose = maxima[j][f"{kind}_k_pose"]
            values = model.mk_gk(chain, pose)[col]
            n = abs(model.normalise(values, [printed[x][col] for x in JOINTS])[k])
            assert 98 <= n <= 100, (j, kind, n)
            ours, paper = maxima[j][f"{kind}_k_max"], table5[j][f"{kind}_k_max"]
            if abs(ours / paper - 1.0) < 0.005:
                assert n == 100, (j, kind)


def test_table5_search_is_deterministic(chain):
    ranges = description.load_work_ranges()
    a = model.table5_maxima(chain, ranges, grid_points=5)
    b = model.table5_maxima(chain, ranges, grid_points=5)
    assert a == b


# --- eq. (7), (8) against Pinocchio ---------------------------------------------------------

def test_mk_gk_equals_an_independent_pinocchio_computation(chain):
    pmodel = pin.buildModelFromUrdf(str(description.urdf_path()))
    for q in _random_poses(20, seed=5):
        M, G = model.mk_gk(chain, q)
        M_pin, G_pin = _pinocchio_mk_gk(pmodel, q)
        np.testing.assert_allclose(M, M_pin, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(G, G_pin, rtol=1e-12, atol=1e-14)


def test_gk_in_newton_metres_is_minus_pinocchios_generalised_gravity(chain):
    """Eq. (8) is the torque gravity exerts; Pinocchio's g(q) is the torque that holds it."""
    pmodel = pin.buildModelFromUrdf(str(description.urdf_path()))
    pmodel.gravity.linear = np.array([0.0, 0.0, -model.STANDARD_GRAVITY])
    pdata = pmodel.createData()
    for q in _random_poses(20, seed=6):
        tau_g = model.gravity_torques_nm(chain, q)
        np.testing.assert_allclose(tau_g, -pin.computeGeneralizedGravity(pmodel, pdata, q), atol=1e-12)


def test_mk_gk_on_any_serial_chain_with_fixed_joints_and_rpy(tmp_path):
    path = tmp_path / "synthetic.urdf"
    path.write_text(SYNTHETIC_URDF)
    chain = urdf.load_chain(path)
    pmodel = pin.buildModelFromUrdf(str(path))  # merges fixed links into their parents itself
    for g_hat in ((0.0, 0.0, -1.0), (0.6, 0.0, -0.8)):
        for q in np.random.default_rng(8).uniform(-1.0, 1.0, (10, 3)):
            M, G = model.mk_gk(chain, q, g_hat=g_hat)
            M_pin, G_pin = _pinocchio_mk_gk(pmodel, model_q(pmodel, q), g_hat)
            np.testing.assert_allclose(M, M_pin, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(G, G_pin, rtol=1e-12, atol=1e-14)


def test_batch_equals_scalar(chain):
    Q = _random_poses(50, seed=9)
    Mb, Gb = model.mk_gk_batch(chain, Q)
    for q, mb, gb in zip(Q, Mb, Gb):
        M, G = model.mk_gk(chain, q)
        np.testing.assert_allclose(M, mb, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(G, gb, rtol=1e-12, atol=1e-15)


def test_j1_has_no_gravity_torque(chain):
    for q in _random_poses(20, seed=10):
        assert abs(model.mk_gk(chain, q)[1][0]) < 1e-15


def test_gk_at_home_is_the_j6_offset_only(chain):
    """Straight up, every centre of mass is on the vertical through J1 except links 6 and 7,
    which J6's X = 15 mm puts 15 mm off in +x: only J2 and J4 (axes -Y) feel it, as
    G = ((0.015, 0, z) x m g_hat) . (0, -1, 0) = -0.015 m."""
    _, G = model.mk_gk(chain, [0.0] * 7)
    m67 = chain.link("link6").inertial.mass + chain.link("link7").inertial.mass
    expected = [0.0, -0.015 * m67, 0.0, -0.015 * m67, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(G, expected, atol=1e-15)


def test_mk_at_home_is_the_point_mass_sum():
    """M_2 at q = 0: eq. (7) by hand, every CM on the vertical line through J2 except the
    15 mm J6 offset of links 6 and 7 (which J2's -Y axis sees as distance in x)."""
    chain = urdf.load_chain(description.urdf_path())
    t3 = description.load_arm_table3()
    z = np.cumsum([t3.rows[j].origin_m[2] for j in JOINTS])
    expected = 0.0
    for i in range(1, 7):
        link = chain.link(f"link{i + 1}").inertial
        dz = z[i] + link.com[2] - z[1]
        dx = 0.015 if i >= 5 else 0.0
        expected += link.mass * (dx ** 2 + dz ** 2)
    assert model.mk_gk(chain, [0.0] * 7)[0][1] == pytest.approx(expected, rel=1e-12)


# --- normalisation, section 4.1 ------------------------------------------------------------

def test_normalise_multiplies_rounds_half_away_from_zero_and_clips():
    assert model.normalise([0.5, -0.5, 1.49, -1.5, 2.5, 250.0, -250.0, 0.0], 1.0) == [1, -1, 1, -2, 3, 100, -100, 0]
    out = model.normalise([0.01, 1.0, 0.0081], [72.52, 30.15, 12345.68])
    assert out == [1, 30, 100] and all(type(v) is int for v in out)
    assert model.normalise([1.379], [72.52]) == [100]
    assert model.normalise([-0.9175], [108.99]) == [-100]


def test_normalise_rejects_bad_input():
    with pytest.raises(ModelError, match="2 values but 3 factors"):
        model.normalise([1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(ModelError, match="entry 1"):
        model.normalise([1.0, float("nan")], 1.0)


def test_mk_gk_rejects_bad_poses(chain):
    with pytest.raises(ModelError, match="need 7 joint angles"):
        model.mk_gk(chain, [0.0] * 6)
    with pytest.raises(ModelError, match="finite"):
        model.mk_gk(chain, [0.0, 0.0, float("inf"), 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ModelError, match="shape"):
        model.mk_gk_batch(chain, np.zeros((3, 6)))


def test_normalisers_from_maxima_is_100_over_max():
    P = model.normalisers_from_maxima({"J1": {"M_k_max": 1.379, "G_k_max": 0.0}})
    assert P["J1"] == (pytest.approx(72.516, rel=1e-4), 0.0)
