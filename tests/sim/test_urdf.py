"""The generated TA-40 URDF in PyBullet: loadable, and frame-exact against the DH model (the
generated text and the frame conversions in ``tests/unit/test_urdf_text.py``)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ta40_task.assets import urdf_path
from ta40_task.kinematics.fk import fk, fk_frames
from ta40_task.kinematics.robot import TA40
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.arm import TA40Arm
from ta40_task.sim.bullet import (
    BASE_LINK_INDEX,
    BulletClient,
    BulletClientClosedError,
    quat_xyzw_to_matrix,
)

N_SAMPLES = 1000
FRAME_TOL = 1e-9


@pytest.fixture(scope="module")
def client():
    c = BulletClient()
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def arm(client):
    return TA40Arm(client, TA40)


@pytest.fixture(scope="module")
def sampled(arm):
    """Random in-limit configurations and the PyBullet frames base_link, link_1..6, tool."""
    rng = np.random.default_rng(20240601)
    q = rng.uniform(TA40.q_min, TA40.q_max, size=(N_SAMPLES, 6))
    frames = np.empty((N_SAMPLES, 8, 4, 4))
    for k in range(N_SAMPLES):
        frames[k, :7] = arm.link_frames(q[k])
        frames[k, 7] = arm.tool_pose()
    return q, frames


@pytest.fixture(scope="module")
def urdf_xml():
    return ET.fromstring(urdf_path().read_bytes())


def test_loads_in_direct(client, arm):
    joints = client.joint_indices_by_name(arm.body)
    links = client.link_indices_by_name(arm.body)
    assert {f"joint_{i}" for i in range(1, 7)} <= joints.keys()
    assert links["base_link"] == BASE_LINK_INDEX
    assert {"tool", *(f"link_{i}" for i in range(1, 7))} <= links.keys()
    assert len(client.movable_joint_indices(arm.body)) == 6


def test_link_frames_equal_dh_frames(sampled):
    q, frames = sampled
    expected = fk_frames(q)
    pos_err = np.abs(frames[:, :7, :3, 3] - expected[..., :3, 3]).max()
    rot_err = np.abs(frames[:, :7, :3, :3] - expected[..., :3, :3]).max()
    assert pos_err < FRAME_TOL
    assert rot_err < FRAME_TOL
    tool_err = np.abs(frames[:, 7] - fk(q) @ TA40.tool).max()
    assert tool_err < FRAME_TOL


def test_link_frames_follow_base_pose(client):
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = quat_xyzw_to_matrix([0.1, -0.2, 0.3, 0.9])
    T_world_base[:3, 3] = [1.0, -2.0, 0.5]
    moved = TA40Arm(client, TA40, base_T_world=T_world_base)
    q = np.array([0.3, 0.4, -0.5, 1.0, 0.7, -2.0])
    assert np.abs(moved.link_frames(q) - T_world_base @ fk_frames(q)).max() < FRAME_TOL
    assert np.abs(moved.base_frames(q) - fk_frames(q)).max() < FRAME_TOL


def test_joint_limits_match_description(client, arm, urdf_xml):
    for i, j in enumerate(arm.joint_indices):
        info = client.joint_info(arm.body, j)
        assert info["lower"] == pytest.approx(TA40.q_min_rad[i], abs=1e-12)
        assert info["upper"] == pytest.approx(TA40.q_max_rad[i], abs=1e-12)
        assert info["velocity"] == pytest.approx(TA40.qd_max_rad_s[i], abs=1e-12)
        assert info["effort"] == pytest.approx(TA40.torque_max_nm[i], abs=1e-9)
    for i in range(6):
        joint = urdf_xml.find(f"joint[@name='joint_{i + 1}']")
        assert joint.get("type") == "revolute"
        limit = joint.find("limit")
        assert float(limit.get("lower")) == TA40.q_min_rad[i]  # written exactly
        assert float(limit.get("upper")) == TA40.q_max_rad[i]
        assert float(limit.get("velocity")) == TA40.qd_max_rad_s[i]
        assert float(limit.get("effort")) == TA40.torque_max_nm[i]


def test_masses_and_inertias_are_physical(client, arm, urdf_xml):
    total = 0.0
    links = urdf_xml.findall("link")
    assert len(links) == 1 + 6 + 6 + 1  # base, rotors, DH links, tool
    for link in links:
        inertial = link.find("inertial")
        assert inertial is not None, link.get("name")
        mass = float(inertial.find("mass").get("value"))
        a = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        inertia = np.array(
            [
                [a["ixx"], a["ixy"], a["ixz"]],
                [a["ixy"], a["iyy"], a["iyz"]],
                [a["ixz"], a["iyz"], a["izz"]],
            ]
        )
        eig = np.linalg.eigvalsh(inertia)
        assert mass > 0.0, link.get("name")
        assert eig.min() > 0.0, link.get("name")
        # Triangle inequality of principal moments: a real rigid body.
        assert eig[2] <= eig[0] + eig[1] + 1e-12, link.get("name")
        total += mass
    assert 100.0 < total < 1000.0
    # PyBullet read the same masses (a fixed base reports 0, so links only).
    for name, k in client.link_indices_by_name(arm.body).items():
        if k != BASE_LINK_INDEX:
            xml_mass = float(urdf_xml.find(f"link[@name='{name}']/inertial/mass").get("value"))
            assert client.link_mass(arm.body, k) == pytest.approx(xml_mass, rel=1e-12)


def test_reach(sampled):
    _, frames = sampled
    base_z = frames[:, 0, :3, 2]  # joint-1 axis, through the base_link origin
    r = frames[:, 6, :3, 3] - frames[:, 0, :3, 3]
    radial = np.linalg.norm(r - np.sum(r * base_z, axis=-1, keepdims=True) * base_z, axis=-1)
    assert 1.9 < radial.max() < 2.0


def test_client_close_is_idempotent_and_final():
    c = BulletClient()
    assert c.id >= 0
    c.close()
    c.close()
    assert c.closed
    with pytest.raises(BulletClientClosedError):
        _ = c.id
    with pytest.raises(BulletClientClosedError):
        c.load_urdf(urdf_path())
    with BulletClient() as d:
        assert not d.closed
    assert d.closed
    d.close()


def test_flange_ik_reaches_fk_pose(client, arm):
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(TA40.q_min + 0.2, TA40.q_max - 0.2)
        T = fk(q)
        q_seeded = arm.flange_ik(T, q_seed=q + 0.05, max_iterations=200, residual_threshold=1e-10)
        arm.set_q(q - 0.05)
        q_state = arm.flange_ik(T, max_iterations=200, residual_threshold=1e-10)
        assert np.abs(arm.q() - (q - 0.05)).max() < 1e-12  # IK leaves the state alone
        for q_ik in (q_seeded, q_state):
            assert np.abs(fk(q_ik) - T).max() < 1e-5


@pytest.mark.parametrize("kind", [ToolKind.HOT_STAB, ToolKind.TORQUE_TOOL])
def test_tool_urdfs_match_the_generator_and_fk(kind):
    from ta40_task.sim.urdf import TOOL_URDF_NAMES, make_urdf_for_tool, robot_with_tool

    path = urdf_path(TOOL_URDF_NAMES[kind])
    assert path.read_text() == make_urdf_for_tool(kind)
    robot = robot_with_tool(kind)
    rng = np.random.default_rng(31)
    with BulletClient() as c:
        arm = TA40Arm(c, robot, urdf=path)
        assert c.link_mass(arm.body, arm.tool_index) > 1.0  # the tool has real mass
        for q in rng.uniform(robot.q_min, robot.q_max, size=(50, 6)):
            arm.set_q(q)
            np.testing.assert_allclose(arm.tool_pose(), fk(q) @ robot.tool, atol=FRAME_TOL)


@pytest.mark.parametrize("angle", [0.0, 0.13, math.pi / 24, 1.0, 2.5])
def test_tool_cylinders_collide_at_their_radius(angle):
    # PyBullet turns URDF cylinders into faceted hulls 1 mm fatter unless told not to; that
    # would eat two thirds of the hot stab's 1.5 mm radial clearance.
    from ta40_task.kinematics.se3 import rot_z, translate
    from ta40_task.panel.interfaces import Box, HotStabSpec
    from ta40_task.sim.urdf import TOOL_URDF_NAMES, robot_with_tool

    spec = HotStabSpec()
    with BulletClient() as c:
        arm = TA40Arm(
            c,
            robot_with_tool(ToolKind.HOT_STAB),
            urdf=urdf_path(TOOL_URDF_NAMES[ToolKind.HOT_STAB]),
        )
        T_world_tool = arm.tool_pose()
        depths = []
        for inset in (0.0005, -0.0005):  # probe face 0.5 mm inside, then 0.5 mm outside
            half = 0.005
            T = (
                T_world_tool
                @ rot_z(angle)
                @ translate(x=spec.stab_radius_m - inset + half, z=-0.05)
            )
            (probe,) = c.create_static_body([Box(np.eye(4), (half, half, half), (1, 1, 1, 1))], T)
            depths.append(c.penetration_m(arm.body, probe, link_a=arm.tool_index))
            c.remove_body(probe)
    assert depths[0] == pytest.approx(0.0005, abs=5e-5)
    assert depths[1] == 0.0


def test_a_removed_bodys_id_given_again_carries_nothing_of_it():
    """PyBullet gives a removed body's id to the next body: the adapter's record of what it
    draws, and its cached base COM offset, must then be the new body's."""
    from ta40_task.panel.interfaces import Box, Cyl

    red, blue = (1.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, 1.0)
    with BulletClient() as c:
        arm = TA40Arm(c, TA40)  # its base link's COM is off the link frame
        c.base_poses(arm.body, np.eye(4)[None])  # caches that offset
        (box,) = c.create_static_body([Box(np.eye(4), (0.1, 0.1, 0.1), red)], np.eye(4))
        c.remove_body(box)
        c.remove_body(arm.body)
        T_joint = np.eye(4)
        T_joint[:3, 3] = (1.0, 2.0, 3.0)
        (new,) = c.create_static_body([Cyl(np.eye(4), 0.05, 0.2, blue)], T_joint)
        assert new == arm.body  # the id comes back
        assert [(p.body, p.link, p.rgba) for p in c.drawn_parts()] == [(new, -1, blue)]
        T_to = np.eye(4)
        T_to[:3, 3] = (0.5, 0.0, 0.0)
        c.reset_base_pose(new, c.base_poses(new, T_to[None])[0])
        np.testing.assert_allclose(c.link_pose(new, -1), T_to, atol=1e-12)
