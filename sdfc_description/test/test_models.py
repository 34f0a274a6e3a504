"""The generated arm models: URDF and MJCF agree with each other, with the YAML they come from
and with Pinocchio; every scene loads and steps without a MuJoCo warning; files are current."""
import math
import importlib.util
import pathlib
import re
import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from sdfc import description, urdf
from sdfc.model import STANDARD_GRAVITY

PKG = pathlib.Path(__file__).resolve().parents[1]
JOINTS = description.JOINTS
LINKS = tuple(f"link{k}" for k in range(1, 8))


def _make_models():
    spec = importlib.util.spec_from_file_location("make_models", PKG / "scripts" / "make_models.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_models"] = mod  # dataclasses look their module up while it is executed
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def chain():
    return urdf.load_chain(description.urdf_path())


@pytest.fixture(scope="module")
def mj():
    return mujoco.MjModel.from_xml_path(str(description.scene_path()))


@pytest.fixture(scope="module")
def pin_model():
    m = pin.buildModelFromUrdf(str(description.urdf_path()))
    return m


def _random_poses(n, seed):
    ranges = description.load_work_ranges()
    lo = np.array([ranges[j][0] for j in JOINTS])
    hi = np.array([ranges[j][1] for j in JOINTS])
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(JOINTS)))


def _jid(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)


def _bid(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _same_up_to_last_bits(committed: str, generated: str, rel: float = 1e-12) -> bool:
    """The texts are the same except for numbers that agree within ``rel`` (relative, and 1e-15
    absolute). make_models writes full-precision floats made with libm and BLAS (asin, atan2,
    norms), whose last bits depend on the CPU: the committed files were made on another one."""
    text_a, text_b = _NUMBER.split(committed), _NUMBER.split(generated)
    if text_a != text_b:
        return False
    for x, y in zip(_NUMBER.findall(committed), _NUMBER.findall(generated)):
        if x != y and not math.isclose(float(x), float(y), rel_tol=rel, abs_tol=1e-15):
            return False
    return True


def test_generated_files_are_current(tmp_path):
    written = _make_models().generate(tmp_path)
    assert len(written) == 3
    for path in written:
        rel = path.relative_to(tmp_path)
        assert _same_up_to_last_bits((PKG / rel).read_text(), path.read_text()), (
            f"{rel} is stale: run scripts/make_models.py")


def test_the_staleness_check_ignores_last_bits_only():
    line = '<origin xyz="0 0 0.1565" rpy="-0.26179938779914946 0 0"/>'
    assert _same_up_to_last_bits(line, line.replace("0.26179938779914946", "0.2617993877991495"))
    assert not _same_up_to_last_bits(line, line.replace("0.1565", "0.1566"))
    assert not _same_up_to_last_bits(line, line.replace("rpy", "xyz"))
    assert not _same_up_to_last_bits(line, line.replace("0.26179938779914946", "0.26179939"))


def test_mjcf_names_and_settings_follow_the_interfaces(mj):
    assert [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj.njnt)] == list(JOINTS)
    assert _bid(mj, "base") >= 0
    for k, name in enumerate(LINKS):
        b = _bid(mj, name)
        assert b >= 0 and mj.jnt_bodyid[_jid(mj, JOINTS[k])] == b
    assert mj.nu == 0, "no actuators: the plant drives joints through qfrc_applied"
    assert np.all(mj.dof_armature == 0) and np.all(mj.dof_damping == 0) and np.all(mj.dof_frictionloss == 0)
    assert mj.opt.timestep == 0.001
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_array_equal(mj.opt.gravity, [0.0, 0.0, -STANDARD_GRAVITY])


def test_urdf_masses_and_coms_are_table3(chain):
    t3 = description.load_arm_table3()
    for k, j in enumerate(JOINTS):
        row = t3.rows[j]
        link = chain.link(LINKS[k])
        expected_mass = row.mass_kg if row.mass_kg > 0 else t3.stand_in_mass_kg
        assert link.inertial.mass == expected_mass
        assert link.inertial.com == (0.0, 0.0, row.cm_m)
        joint = chain.movable_joints[k]
        assert joint.xyz == row.origin_m and joint.rpy == (0.0, 0.0, 0.0)
        assert joint.axis == row.axis
    # The stand-in is tiny against every Table 3 mass.
    assert t3.rows["J7"].mass_kg == 0.0 and t3.stand_in_mass_kg <= 0.001


def test_urdf_limits_come_from_tables_2_and_8(chain):
    ranges = description.load_work_ranges()
    motors = description.load_motors()
    for joint in chain.movable_joints:
        assert (joint.lower, joint.upper) == ranges[joint.name]
        m = motors[joint.name]
        assert joint.velocity == pytest.approx(m.max_joint_speed_rad_s, rel=1e-15)
        assert joint.effort == pytest.approx(m.rated_torque_nm * m.gear_ratio, rel=1e-15)


def test_mjcf_joint_ranges_are_the_urdf_limits(chain, mj):
    for joint in chain.movable_joints:
        j = _jid(mj, joint.name)
        assert mj.jnt_limited[j]
        np.testing.assert_array_equal(mj.jnt_range[j], [joint.lower, joint.upper])


def test_urdf_and_mjcf_have_the_same_masses_coms_and_inertias(chain, mj):
    for name in LINKS:
        ine = chain.link(name).inertial
        b = _bid(mj, name)
        assert mj.body_mass[b] == pytest.approx(ine.mass, rel=1e-15)
        # MuJoCo stores the inertia in its principal frame: rotate back to the body frame.
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, mj.body_iquat[b])
        rot = rot.reshape(3, 3)
        np.testing.assert_allclose(mj.body_ipos[b], ine.com, atol=1e-15)
        inertia_mj = rot @ np.diag(mj.body_inertia[b]) @ rot.T
        np.testing.assert_allclose(inertia_mj, ine.inertia_in_link_frame(), atol=1e-12 * np.trace(inertia_mj))
    assert mj.body_mass[_bid(mj, "base")] == 0.0 and chain.link("base").inertial is None


def test_link_inertias_are_distributed_not_point_masses(chain):
    """Each Table 3 link has a physical inertia (positive definite, triangle inequality) that
    is not negligible beside its point-mass term about its own joint (>= 1 %)."""
    for name in LINKS[:6]:
        ine = chain.link(name).inertial
        eig = np.linalg.eigvalsh(ine.inertia_in_link_frame())
        assert eig.min() > 0
        assert eig[0] + eig[1] >= eig[2]
        point = ine.mass * (ine.com[2] ** 2)
        assert eig.max() >= 0.01 * point


def test_forward_kinematics_agree_urdf_mujoco_pinocchio(chain, mj, pin_model):
    """Every joint frame at 100 random poses within 1e-9 m (anchor) and 1e-9 (axis, rotation)."""
    d = mujoco.MjData(mj)
    pdata = pin_model.createData()
    assert [pin_model.names[i] for i in range(1, pin_model.njoints)] == list(JOINTS)
    worst = 0.0
    for q in _random_poses(100, seed=1):
        d.qpos[:] = q
        mujoco.mj_kinematics(mj, d)
        pin.forwardKinematics(pin_model, pdata, q)
        frames = chain.joint_frames(q)
        for k, joint in enumerate(chain.movable_joints):
            t = frames[k]
            axis_world = t[:3, :3] @ np.array(joint.axis)
            j = _jid(mj, joint.name)
            b = _bid(mj, LINKS[k])
            opl = pdata.oMi[k + 1]
            for other_pos in (d.xanchor[j], d.xpos[b], opl.translation):
                worst = max(worst, np.abs(t[:3, 3] - other_pos).max())
            for other_rot in (d.xmat[b].reshape(3, 3), opl.rotation):
                worst = max(worst, np.abs(t[:3, :3] - other_rot).max())
            worst = max(worst, np.abs(axis_world - d.xaxis[j]).max())
    assert worst < 1e-9


def test_forward_kinematics_of_home_is_the_table3_stack(chain):
    """At q = 0 the anchors are Table 3's offsets summed (arm straight up, J6 15 mm off in x)."""
    t3 = description.load_arm_table3()
    expected = np.cumsum([t3.rows[j].origin_m for j in JOINTS], axis=0)
    got = np.array([t[:3, 3] for t in chain.joint_frames([0.0] * 7)])
    np.testing.assert_allclose(got, expected, atol=1e-15)
    assert got[-1] == pytest.approx([0.015, 0.0, 0.8936], abs=1e-12)


def test_gravity_torques_agree_pinocchio_mujoco(mj, pin_model):
    d = mujoco.MjData(mj)
    pdata = pin_model.createData()
    pin_model.gravity.linear = np.array(mj.opt.gravity)
    worst = 0.0
    for q in _random_poses(50, seed=2):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(mj, d)
        g_pin = pin.computeGeneralizedGravity(pin_model, pdata, q)
        worst = max(worst, np.abs(g_pin - d.qfrc_bias).max())
    assert worst < 1e-8


def test_mass_matrices_agree_pinocchio_mujoco(mj, pin_model):
    """Same inertia tensors in both files: the joint-space mass matrices match."""
    d = mujoco.MjData(mj)
    pdata = pin_model.createData()
    full = np.zeros((mj.nv, mj.nv))
    for q in _random_poses(20, seed=3):
        d.qpos[:] = q
        mujoco.mj_forward(mj, d)
        mujoco.mj_fullM(mj, d, full)
        m_pin = pin.crba(pin_model, pdata, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        np.testing.assert_allclose(m_pin, full, atol=1e-10)


def test_keyframes_are_the_postures(mj):
    postures = description.load_postures()
    assert set(postures) >= {"home", "P1", "P2", "P3", "P4"}
    assert mj.nkey == len(postures)
    d = mujoco.MjData(mj)
    ranges = description.load_work_ranges()
    for name, q in postures.items():
        k = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_KEY, name)
        assert k >= 0, name
        mujoco.mj_resetDataKeyframe(mj, d, k)
        np.testing.assert_allclose(d.qpos, q, atol=1e-15)
        for j, v in zip(JOINTS, q):
            assert ranges[j][0] <= v <= ranges[j][1], (name, j)
        mujoco.mj_forward(mj, d)
        assert d.ncon == 0, f"{name}: the arm touches the floor or itself"


@pytest.mark.parametrize("path_fn", [description.mjcf_path, description.scene_path], ids=["arm", "scene"])
def test_every_scene_and_keyframe_steps_1s_without_warnings(path_fn):
    """1 s (1000 steps) under bounded random joint torques, from every keyframe, no warning.

    The torque bound is a joint acceleration of 20 rad/s^2 times the joint's own inertia at the
    start, so even link 7 (1 g, no armature in the MJCF) is driven reasonably.
    """
    m = mujoco.MjModel.from_xml_path(str(path_fn()))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(4)
    assert m.nkey == 5, "both files carry the keyframes (scene.xml includes the arm)"
    full = np.zeros((m.nv, m.nv))
    for key in range(m.nkey):
        mujoco.mj_resetDataKeyframe(m, d, key)
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        bound = 20.0 * np.diag(full)
        for _ in range(1000):
            d.qfrc_applied[:] = rng.uniform(-bound, bound)
            mujoco.mj_step(m, d)
        warnings = {mujoco.mjtWarning(i).name: int(d.warning[i].number) for i in range(len(d.warning))
                    if d.warning[i].number}
        assert not warnings, f"key {key}: {warnings}"
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
        assert d.time == pytest.approx(1.0)


def test_pinocchio_reads_the_same_masses(pin_model, chain):
    for k, name in enumerate(LINKS):
        ine = chain.link(name).inertial
        assert pin_model.inertias[k + 1].mass == pytest.approx(ine.mass, rel=1e-15)
        np.testing.assert_allclose(pin_model.inertias[k + 1].lever, ine.com, atol=1e-15)


def test_make_models_refuses_inconsistent_assumptions(tmp_path):
    """A link whose modules and tube outweigh Table 3's mass cannot close mass and CM."""
    import shutil

    from sdfc.errors import DescriptionError

    cfg = tmp_path / "config"
    shutil.copytree(PKG / "config", cfg)
    text = (cfg / "arm_table3.yaml").read_text()
    text = text.replace("type1: {gear_and_housing_kg: 0.50", "type1: {gear_and_housing_kg: 5.00")
    (cfg / "arm_table3.yaml").write_text(text)
    with pytest.raises(DescriptionError) as exc:
        _make_models().generate(tmp_path / "out", cfg)
    assert "arm_table3.yaml" in str(exc.value) and "inertia_model.links.link1" in str(exc.value)
