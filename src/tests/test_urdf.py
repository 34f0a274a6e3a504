"""sdfc.urdf: any serial URDF -> Chain, forward kinematics, and errors that name file and field."""
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from sdfc import description, urdf
from sdfc.errors import DescriptionError, ModelError

# A serial chain with what the arm's URDF does not exercise: a root without inertial, fixed
# joints (one before the first movable joint, one inside the chain carrying mass), rpy origins,
# a non-unit axis, a continuous joint and an inertial with its own rpy.
SYNTHETIC_URDF = textwrap.dedent("""\
    <?xml version="1.0"?>
    <robot name="synthetic">
      <link name="world"/>
      <joint name="mount" type="fixed">
        <parent link="world"/><child link="plate"/>
        <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/>
      </joint>
      <link name="plate">
        <inertial><mass value="5.0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
      </link>
      <joint name="a1" type="revolute">
        <parent link="plate"/><child link="l1"/>
        <origin xyz="0 0 0.2" rpy="0 0 0"/>
        <axis xyz="0 0.6 0.8"/>
        <limit lower="-2" upper="2" effort="10" velocity="3"/>
      </joint>
      <link name="l1">
        <inertial><origin xyz="0.05 0.01 0.1" rpy="0.3 0 0"/><mass value="1.5"/>
          <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial>
      </link>
      <joint name="f1" type="fixed">
        <parent link="l1"/><child link="l1b"/>
        <origin xyz="0.02 0 0.25" rpy="0 0.5 -0.4"/>
      </joint>
      <link name="l1b">
        <inertial><origin xyz="0 0.03 0.04"/><mass value="0.7"/>
          <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
      </link>
      <joint name="a2" type="continuous">
        <parent link="l1b"/><child link="l2"/>
        <origin xyz="0 0 0.1" rpy="-0.2 0 0.7"/>
        <axis xyz="1 0 0"/>
      </joint>
      <link name="l2">
        <inertial><origin xyz="0.15 0 0"/><mass value="0.9"/>
          <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
      </link>
      <joint name="a3" type="revolute">
        <parent link="l2"/><child link="l3"/>
        <origin xyz="0.3 0 0" rpy="0 0 1.0"/>
        <axis xyz="0 0 -1"/>
        <limit lower="-1" upper="1" effort="5" velocity="4"/>
      </joint>
      <link name="l3">
        <inertial><origin xyz="0.1 0.02 0"/><mass value="0.4"/>
          <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
      </link>
    </robot>
    """)


@pytest.fixture()
def synthetic(tmp_path):
    path = tmp_path / "synthetic.urdf"
    path.write_text(SYNTHETIC_URDF)
    return path


def test_arm_urdf_parses_to_the_seven_joint_chain():
    chain = urdf.load_chain(description.urdf_path())
    assert chain.robot_name == "sdfc_arm"
    assert chain.dof == 7 and chain.joint_names == description.JOINTS
    assert [ln.name for ln in chain.links] == ["base"] + [f"link{k}" for k in range(1, 8)]
    assert chain.movable_joints[1].axis == (0.0, -1.0, 0.0)  # Table 3: J2 about -Y
    assert chain.movable_joints[5].xyz == (0.015, 0.0, 0.053)  # J6's X = 15 mm in its origin


def test_synthetic_chain_parses_fixed_continuous_and_normalises_axes(synthetic):
    chain = urdf.load_chain(synthetic)
    assert [j.name for j in chain.joints] == ["mount", "a1", "f1", "a2", "a3"]
    assert chain.joint_names == ("a1", "a2", "a3")
    a1, a2 = chain.movable_joints[:2]
    assert a1.axis == pytest.approx((0.0, 0.6, 0.8)) and (a1.lower, a1.upper, a1.effort, a1.velocity) == (-2, 2, 10, 3)
    assert a2.type == "continuous" and a2.lower is None and a2.upper is None
    assert chain.link("world").inertial is None
    ine = chain.link("l1").inertial
    assert ine.mass == 1.5 and ine.rpy == (0.3, 0.0, 0.0) and ine.inertia[0][1] == 0.001


def test_joint_frames_match_pinocchio_on_a_chain_with_fixed_joints_and_rpy(synthetic):
    chain = urdf.load_chain(synthetic)
    model = pin.buildModelFromUrdf(str(synthetic))
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(-1.0, 1.0, 3)
        pin.forwardKinematics(model, data, model_q(model, q))
        frames = chain.joint_frames(q)
        for k in range(3):
            np.testing.assert_allclose(frames[k][:3, 3], data.oMi[k + 1].translation, atol=1e-12)
            np.testing.assert_allclose(frames[k][:3, :3], data.oMi[k + 1].rotation, atol=1e-12)


def model_q(model, q):
    """Pinocchio's configuration for joint angles q: continuous joints take (cos, sin)."""
    out = []
    for k, jm in enumerate(model.joints[1:]):
        if jm.nq == 2:
            out += [np.cos(q[k]), np.sin(q[k])]
        else:
            out.append(q[k])
    return np.array(out)


def test_link_frames_cover_fixed_links(synthetic):
    chain = urdf.load_chain(synthetic)
    frames = chain.link_frames([0.0, 0.0, 0.0])
    assert len(frames) == len(chain.links)
    mount = chain.joints[0].origin_matrix()
    np.testing.assert_allclose(frames[1], mount, atol=1e-15)


def test_chain_from_string_names_its_source():
    chain = urdf.chain_from_string(SYNTHETIC_URDF, source="/robot_description")
    assert chain.source == "/robot_description" and chain.dof == 3


def test_wrong_pose_length_is_a_model_error():
    chain = urdf.load_chain(description.urdf_path())
    with pytest.raises(ModelError, match="need 7 joint angles"):
        chain.joint_frames([0.0] * 6)


def _bad(text_from, text_to):
    assert text_from in SYNTHETIC_URDF, text_from
    return SYNTHETIC_URDF.replace(text_from, text_to, 1)


BAD_URDFS = {
    "missing mass": (_bad('<mass value="1.5"/>', ""), "link[l1].inertial.mass", "missing"),
    "bad mass": (_bad('<mass value="1.5"/>', '<mass value="heavy"/>'), "link[l1].inertial.mass.value", "number"),
    "negative mass": (_bad('<mass value="1.5"/>', '<mass value="-1"/>'), "link[l1].inertial.mass.value", ">= 0"),
    "missing inertia": (_bad('<inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.015"/>', ""),
                        "link[l1].inertial.inertia", "missing"),
    "short xyz": (_bad('xyz="0 0 0.2"', 'xyz="0 0.2"'), "joint[a1].origin.xyz", "3 finite numbers"),
    "bad axis": (_bad('<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'), "joint[a2].axis.xyz", "zero vector"),
    "prismatic": (_bad('name="a3" type="revolute"', 'name="a3" type="prismatic"'), "joint[a3].type", "not supported"),
    "no limit": (_bad('<limit lower="-1" upper="1" effort="5" velocity="4"/>', ""), "joint[a3].limit", "missing"),
    "undefined link": (_bad('<child link="l3"/>', '<child link="l9"/>'), "joint[a3].child", "not defined"),
    "branch": (_bad("</robot>", '<joint name="b" type="fixed"><parent link="l2"/><child link="extra"/></joint>'
                                '<link name="extra"/></robot>'), "joint[", "not a serial chain"),
    "two roots": (_bad("</robot>", '<link name="stray"/></robot>'), "link", "exactly one root"),
    "duplicate link": (_bad("</robot>", '<link name="l3"/></robot>'), "link[l3]", "duplicate"),
    "not a robot": ('<?xml version="1.0"?><model name="x"/>', "robot", "root element must be <robot>"),
    "limit lower > upper": (_bad('lower="-1" upper="1"', 'lower="1" upper="-1"'), "joint[a3].limit", "lower"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_raises_description_error_naming_file_and_field(tmp_path, case):
    text, field, reason = BAD_URDFS[case]
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(DescriptionError) as exc:
        urdf.load_chain(path)
    err = exc.value
    assert err.file == str(path)
    assert err.field is not None and err.field.startswith(field), err.field
    assert reason in err.reason
    assert str(path) in str(err) and err.field in str(err)


def test_missing_urdf_file_names_the_file(tmp_path):
    with pytest.raises(DescriptionError, match="nope.urdf: file not found"):
        urdf.load_chain(tmp_path / "nope.urdf")


def test_malformed_xml_names_the_file(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text(SYNTHETIC_URDF[:300])
    with pytest.raises(DescriptionError) as exc:
        urdf.load_chain(path)
    assert exc.value.file == str(path) and "malformed XML" in exc.value.reason
