"""sdfc.frames: link-to-link transforms composed along the chain equal Pinocchio's forward kinematics."""
import math

import numpy as np
import pytest

from sdfc import description, frames, urdf
from sdfc.errors import ModelError

pin = pytest.importorskip("pinocchio")

TOL = 1e-9  # [m] and [rad]


def arm_text() -> str:
    return description.urdf_path().read_text()


def variant_text() -> str:
    """The arm with what the real URDF lacks: fixed joints before and after the chain (a world
    mount and a tool flange, both rotated), and a movable joint with a rotated origin and an
    oblique axis."""
    text = arm_text()
    j4 = '<origin xyz="0 0 0.2295" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>'
    assert text.count(j4) == 1
    text = text.replace(j4, '<origin xyz="0.01 -0.02 0.2295" rpy="0.3 -0.2 0.7"/>\n    <axis xyz="0 0.6 -0.8"/>')
    world = ('<link name="world"/>\n'
             '  <joint name="base_mount" type="fixed"><parent link="world"/><child link="base"/>'
             '<origin xyz="0.4 -0.25 0.8" rpy="0.1 -0.4 2.5"/></joint>\n  <link name="base">')
    text = text.replace('<link name="base">', world, 1)
    tool = ('<joint name="flange" type="fixed"><parent link="link7"/><child link="tool0"/>'
            '<origin xyz="0 0.02 0.07" rpy="3.141592653589793 0 0.5"/></joint>\n'
            '  <link name="tool0"/>\n</robot>')
    return text.replace("</robot>", tool)


@pytest.fixture(params=["arm", "variant"])
def urdf_file(request, tmp_path):
    if request.param == "arm":
        return description.urdf_path()
    path = tmp_path / "variant.urdf"
    path.write_text(variant_text())
    return path


def random_poses(chain, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([j.lower if j.lower is not None else -math.pi for j in chain.movable_joints])
    hi = np.array([j.upper if j.upper is not None else math.pi for j in chain.movable_joints])
    return [rng.uniform(lo - 0.5, hi + 0.5) for _ in range(n)]  # a little beyond the limits too


def pin_fk(model, data, chain, q):
    """Pinocchio's world placement of every link frame at the pose q (chain order) [rad]."""
    qp = pin.neutral(model)
    for name, v in zip(chain.joint_names, q):
        qp[model.joints[model.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(model, data, qp)
    return {ln.name: data.oMf[model.getFrameId(ln.name, pin.BODY)] for ln in chain.links}


def compose(chain, transforms):
    """World placements by composing the transforms (Pinocchio's own quaternion conversion)."""
    by_child = {t.child: t for t in transforms}
    out = {chain.links[0].name: pin.SE3.Identity()}
    for j in chain.joints:
        t = by_child[j.child]
        assert (t.parent, t.joint) == (j.parent, j.name)
        out[j.child] = out[j.parent] * pin.XYZQUATToSE3(np.array([*t.translation, *t.rotation]))
    return out


def test_composed_transforms_equal_pinocchio_fk(urdf_file):
    chain = urdf.load_chain(urdf_file)
    model = pin.buildModelFromUrdf(str(urdf_file))
    data = model.createData()
    cf = frames.ChainFrames(chain)
    assert model.nq == chain.dof == len(cf.moving_joint_names)
    for q in random_poses(chain, 50, seed=12):
        tf = frames.link_transforms(chain, q)
        assert {t.joint for t in tf.static} == {j.name for j in chain.joints if not j.movable}
        assert [t.joint for t in tf.moving] == list(chain.joint_names)
        for t in tf.static + tf.moving:
            assert abs(math.fsum(c * c for c in t.rotation) - 1.0) < 1e-12 and t.rotation[3] >= 0.0
        got = compose(chain, tf.static + tf.moving)
        ref = pin_fk(model, data, chain, q)
        for link, placement in ref.items():
            err = pin.log6(placement.inverse() * got[link])
            assert np.abs(got[link].translation - placement.translation).max() < TOL, link
            assert np.linalg.norm(err.angular) < TOL, link


def test_static_transforms_do_not_depend_on_the_pose(tmp_path):
    path = tmp_path / "variant.urdf"
    path.write_text(variant_text())
    chain = urdf.load_chain(path)
    a, b = (frames.link_transforms(chain, q) for q in random_poses(chain, 2, seed=3))
    assert a.static == b.static and [t.joint for t in a.static] == ["base_mount", "flange"]
    assert a.static[0].parent == "world" and a.static[0].child == "base"
    assert a.moving != b.moving


def test_partial_mapping_gives_only_the_named_joints_in_chain_order():
    chain = urdf.load_chain(description.urdf_path())
    cf = frames.ChainFrames(chain)
    q = dict(zip(chain.joint_names, random_poses(chain, 1, seed=5)[0]))
    partial = {"J5": q["J5"], "J2": q["J2"]}
    got = cf.moving(partial)
    assert [t.joint for t in got] == ["J2", "J5"]
    full = {t.joint: t for t in cf.moving([q[n] for n in chain.joint_names])}
    assert got == (full["J2"], full["J5"])
    assert cf.moving(q) == tuple(full.values())


def test_world_transforms_match_the_chain_fk():
    chain = urdf.load_chain(description.urdf_path())
    q = random_poses(chain, 1, seed=8)[0]
    world = frames.world_transforms(chain, frames.link_transforms(chain, q).moving)
    for link, ref in zip(chain.links, chain.link_frames(q)):
        assert np.abs(world[link.name] - ref).max() < TOL


def test_bad_input_is_refused_with_the_reason():
    chain = urdf.load_chain(description.urdf_path())
    cf = frames.ChainFrames(chain)
    with pytest.raises(ModelError, match="'J9' is not a movable joint"):
        cf.moving({"J1": 0.0, "J9": 0.0})
    with pytest.raises(ModelError, match="need 7 joint angles"):
        cf.moving([0.0] * 6)
    with pytest.raises(ModelError, match="J3: angle must be finite"):
        cf.moving_one("J3", float("nan"))
