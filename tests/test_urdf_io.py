"""URDF in and out: friction prior, transmissions, names, locked joints, sub-chains, removed bodies, the Panda."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from identification.cura6 import cura6
from identification.excitation import random_feasible_trajectory
from identification.identify import identify
from identification.robot import Payload
from identification.urdf import from_urdf
from tests.conftest import require

INERTIAL = ('<inertial><origin xyz="{c}"/><mass value="{m}"/>'
            '<inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial>')


def link(name: str, m: float = 1.0, c: str = "0 0 0.1", i: float = 0.01, box: str | None = None) -> str:
    geom = f'<collision><geometry><box size="{box}"/></geometry></collision>' if box else ""
    return f'<link name="{name}">{geom}{INERTIAL.format(c=c, m=m, i=i)}</link>'


def joint(name: str, parent: str, child: str, kind: str = "revolute", xyz: str = "0 0 0.3", axis: str = "0 1 0",
          extra: str = "") -> str:
    limit = '<limit effort="50" velocity="2"/>' if kind == "continuous" else \
        '<limit lower="-2" upper="2" effort="50" velocity="2"/>'
    if kind == "prismatic":
        limit = '<limit lower="0.01" upper="0.04" effort="20" velocity="0.2"/>'
    body = "" if kind == "fixed" else f'<axis xyz="{axis}"/>{limit}'
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0.1 0 0.2"/>{body}{extra}</joint>')


def transmission(jname: str, ratio: float, rotor: float) -> str:
    return (f'<transmission name="t_{jname}"><type>transmission_interface/SimpleTransmission</type>'
            f'<joint name="{jname}"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>'
            f'<actuator name="m_{jname}"><mechanicalReduction>{ratio}</mechanicalReduction>'
            f'<drake:rotor_inertia value="{rotor}"/><drake:gear_ratio value="{ratio}"/></actuator></transmission>')


def arm_urdf() -> str:
    """A torso joint, a 3-joint arm (one continuous), a fixed flange and tool, a prismatic gripper finger."""
    parts = [link("world", 0.0), link("torso", 5.0), link("base", 2.0),
             link("upper", 3.0, "0.1 0 0.1", box="0.3 0.1 0.4"),
             link("fore", 2.0, "0.1 0 0.1"), link("wrist", 1.0, box="0.1 0.1 0.1"), link("flange", 0.2, "0 0 0.01"),
             link("tool", 1.0, "0 0.02 0.05", box="0.05 0.05 0.12"), link("finger", 0.1, "0 0 0.02")]
    dyn = '<dynamics damping="{d}" friction="{f}"/>'
    parts += [joint("torso_joint", "world", "torso", axis="0 0 1"), joint("base_fixed", "torso", "base", "fixed"),
              joint("j1", "base", "upper", axis="0 0 1", extra=dyn.format(d=0.5, f=1.5)),
              joint("j2", "upper", "fore", "continuous", extra=dyn.format(d=0.4, f=1.2)),
              joint("j3", "fore", "wrist", axis="1 0 0", extra=dyn.format(d=0.1, f=0.3)),
              joint("flange_joint", "wrist", "flange", "fixed", xyz="0 0 0.05"),
              joint("tool_joint", "flange", "tool", "fixed", xyz="0 0 0.01"),
              joint("finger_joint", "tool", "finger", "prismatic", xyz="0 0 0.1", axis="0 1 0",
                    extra='<dynamics damping="3"/>')]
    parts += [transmission("j1", 100.0, 2e-5), transmission("j2", 80.0, 1e-5)]
    return '<?xml version="1.0"?>\n<robot name="arm" xmlns:drake="http://drake.mit.edu">' + "".join(parts) + "</robot>"


@pytest.fixture
def arm_path(tmp_path) -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(arm_urdf())
    return path


def states(n: int, rng, k: int = 30) -> tuple[np.ndarray, ...]:
    return tuple(rng.uniform(-1.5, 1.5, (k, n)) for _ in range(3))


def test_tags_read_friction_transmission_names_and_locks(arm_path):
    robot = from_urdf(arm_path, base_link="base")
    assert robot.joint_names == ["j1", "j2", "j3"]
    assert robot.link_names == ("world", "upper", "fore", "wrist")
    assert np.allclose(robot.viscous, [0.5, 0.4, 0.1]) and np.allclose(robot.coulomb, [1.5, 1.2, 0.3])
    assert np.allclose(robot.friction_prior, np.column_stack([[0.5, 0.4, 0.1], [1.5, 1.2, 0.3]]))
    assert np.allclose(robot.reduction[:2], [100.0, 80.0]) and np.isnan(robot.reduction[2])
    assert np.allclose(robot.rotor_inertia, [2e-5 * 100**2, 1e-5 * 80**2, 0.0])  # reflected, as Drake does
    locked = dict(robot.locked_joints)
    assert locked == {"torso_joint": 0.0, "finger_joint": 0.01}  # 0 clipped into the finger's [0.01, 0.04]
    assert robot.q_min[1] == -np.inf and robot.q_max[1] == np.inf  # continuous: revolute without limits
    assert {c for _, _, c in robot.fixed_links} == {"torso", "base", "flange", "tool", "finger"}
    # the last body carries wrist + flange + tool + finger
    assert np.isclose(robot.model.inertias[3].mass, 1.0 + 0.2 + 1.0 + 0.1)
    # geometry boxes: wrist and tool shapes united in joint 3's frame; no shape on body 2
    boxes = robot.body_boxes
    assert np.all(np.isfinite(boxes[[0, 2]])) and np.all(np.isnan(boxes[1]))
    assert boxes[2, 1, 2] > 0.05 + 0.01 + 0.06 - 1e-9  # tool box top, 0.12 m tall, 6 cm above the tool frame


def test_round_trip_keeps_names_dynamics_friction_and_frames(arm_path, tmp_path, rng):
    robot = from_urdf(arm_path, base_link="base", lock_joints={"finger_joint": 0.03})
    out = tmp_path / "back.urdf"
    text = robot.to_urdf(out)
    assert "link1" not in text and 'name="upper"' in text and "drake:rotor_inertia" in text
    back = from_urdf(out)
    assert back.joint_names == robot.joint_names and back.link_names == robot.link_names
    assert {c for _, _, c in back.fixed_links} == {c for _, _, c in robot.fixed_links}
    q, qd, qdd = states(3, rng)
    assert np.allclose(back.rnea(q, qd, qdd), robot.rnea(q, qd, qdd), atol=1e-9)
    for attr in ("viscous", "coulomb", "rotor_inertia", "q_min", "q_max", "qd_max", "tau_max"):
        assert np.allclose(getattr(back, attr), getattr(robot, attr)), attr
    assert np.allclose(back.reduction[:2], robot.reduction[:2])
    # the fixed and locked frames sit where they did (finger at its locked 0.03 m)
    d1, d2 = robot.model.createData(), back.model.createData()
    pin.framesForwardKinematics(robot.model, d1, q[0])
    pin.framesForwardKinematics(back.model, d2, q[0])
    for name in ("tool", "finger", "flange"):
        a = d1.oMf[robot.model.getFrameId(name)].homogeneous
        b = d2.oMf[back.model.getFrameId(name)].homogeneous
        assert np.allclose(a, b, atol=1e-12), name


def test_identified_friction_and_rotor_inertia_written_back(tmp_path):
    robot = cura6()
    traj = random_feasible_trajectory(robot, harmonics=5, rng=4)
    q, qd, qdd = traj.sample(np.arange(2000) / 100.0)
    fv, fc = np.array([2.0, 2.0, 1.5, 0.5, 0.5, 0.3]), np.array([3.0, 3.0, 2.0, 1.0, 1.0, 0.5])
    ia = np.array([0.0, 0.2, 0.15, 0.05, 0.05, 0.05])
    noise = np.array([0.5, 0.5, 0.4, 0.1, 0.1, 0.1])
    tau = robot.rnea(q, qd, qdd) + fv * qd + fc * np.tanh(qd / 0.01) + ia * qdd
    tau += noise * np.random.default_rng(2).standard_normal(q.shape)
    model = identify(robot, q, qd, qdd, tau, method="lmi", friction="cubic", rotor_inertia=True)
    path = tmp_path / "identified.urdf"
    model.to_urdf(path)
    back = from_urdf(path)
    assert back.link_names == ("base_link", *(f"link{j}" for j in range(1, 7)))
    assert np.allclose(back.params(), model.standard_params(), atol=1e-9)
    assert np.allclose(back.rotor_inertia, model.theta[model.layout.rotor_slice], atol=1e-12)
    c = model.friction_coeffs
    assert np.allclose(back.viscous, c[:, 1]) and np.allclose(back.coulomb, c[:, 0])  # c1 and c0 of the cubic
    jf = back.friction
    assert jf is not None and jf.model == "cubic"
    assert np.allclose(jf.coefficients, c) and np.allclose(jf.velocity_range, model.friction_velocity_range)
    v = np.linspace(-4, 4, 81)[:, None] * np.ones(6)
    assert np.allclose(jf.torque(v), model.friction_torque(v), atol=1e-12)
    # the identified friction is the new prior of a later identification
    assert np.allclose(back.friction_prior[:, 0], c[:, 1])


def test_base_and_tip_choose_the_sub_chain(arm_path, rng):
    full = from_urdf(arm_path, lock_joints={"torso_joint": 0.3})  # locked explicitly: same as base_link=...
    sub = from_urdf(arm_path, base_link="base", lock_joints={"torso_joint": 0.3})
    assert full.n == sub.n == 3
    q, qd, qdd = states(3, rng)
    assert np.allclose(full.rnea(q, qd, qdd), sub.rnea(q, qd, qdd), atol=1e-10)
    # the torso joint free: 4 joints, and the arm's torques at q_torso = 0.3, qd_torso = 0 match the sub-chain
    four = from_urdf(arm_path)
    assert four.n == 4 and four.joint_names[0] == "torso_joint"
    zero = np.zeros((q.shape[0], 1))
    tau4 = four.rnea(np.hstack([zero + 0.3, q]), np.hstack([zero, qd]), np.hstack([zero, qdd]))
    assert np.allclose(tau4[:, 1:], sub.rnea(q, qd, qdd), atol=1e-10)
    # a tip cuts what hangs beyond it, with its mass
    cut = from_urdf(arm_path, base_link="base", tip_link="flange")
    assert np.isclose(cut.model.inertias[3].mass, 1.0 + 0.2)
    assert "tool" not in {c for _, _, c in cut.fixed_links}


def test_bodies_and_payloads_leave_and_join_the_prior(arm_path, rng):
    robot = from_urdf(arm_path, base_link="base")
    no_tool = from_urdf(arm_path, base_link="base", remove_bodies=["tool"])
    assert np.isclose(robot.model.inertias[3].mass - no_tool.model.inertias[3].mass, 1.0)
    assert "tool" in {c for _, _, c in no_tool.fixed_links}  # the frame stays
    # the same by subtracting the tool's inertia, expressed in joint 3's frame, from the full prior
    f = robot.model.frames[robot.model.getFrameId("tool")]
    tool = f.placement.act(pin.Inertia(1.0, np.array([0.0, 0.02, 0.05]), 0.01 * np.eye(3)))
    sub = robot.subtract_payload(tool)
    assert np.allclose(sub.params(), no_tool.params(), atol=1e-12)
    assert np.allclose(sub.add_payload(tool).params(), robot.params(), atol=1e-12)
    q, qd, qdd = states(3, rng)
    assert np.allclose(sub.rnea(q, qd, qdd), no_tool.rnea(q, qd, qdd), atol=1e-10)
    # a payload box on a named body, stacked (unlike with_payload, which replaces)
    two = robot.add_payload(Payload(0.5), body="j2").add_payload(Payload(0.5), body="fore")
    assert np.isclose(two.model.inertias[2].mass, robot.model.inertias[2].mass + 1.0)
    with pytest.raises(ValueError, match="non-physical"):
        robot.subtract_payload(10.0)
    with pytest.raises(ValueError, match="no joint or moving link named 'hand'"):
        robot.add_payload(1.0, body="hand")


def test_bad_names_and_unlocked_prismatic_are_clear_errors(arm_path):
    with pytest.raises(ValueError, match="tip_link 'nope' is not a link"):
        from_urdf(arm_path, tip_link="nope")
    with pytest.raises(ValueError, match="lock_joints names 'j9'"):
        from_urdf(arm_path, lock_joints=["j9"])
    with pytest.raises(ValueError, match="not below base_link"):
        from_urdf(arm_path, base_link="fore", tip_link="upper")
    with pytest.raises(ValueError, match="finger_joint.*only revolute"):
        from_urdf(arm_path, base_link="base", lock_non_revolute=False)


# --- priors that cannot be physical, links without <inertial>, unspecified limits ------------------------------------
def _with(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


@pytest.mark.parametrize("old,new,match", [
    pytest.param('<link name="fore"><inertial><origin xyz="0.1 0 0.1"/><mass value="2.0"/>',
                 '<link name="fore"><inertial><origin xyz="0.1 0 0.1"/><mass value="-3.59"/>',
                 r"link 'fore': <inertial> mass -3.59 kg: a mass must be a finite number >= 0", id="negative mass"),
    pytest.param('<mass value="3.0"/><inertia ixx="0.01" iyy="0.01"',
                 '<mass value="3.0"/><inertia ixx="-0.01" iyy="0.01"',
                 r"link 'upper': <inertial> inertia is not positive \(semi-\)definite", id="not definite"),
    pytest.param('0.1 0.1 0.1"/></geometry></collision><inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>'
                 '<inertia ixx="0.01" iyy="0.01" izz="0.01"', '0.1 0.1 0.1"/></geometry></collision><inertial>'
                 '<origin xyz="0 0 0.1"/><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.05"',
                 r"link 'wrist': <inertial> principal moments .* violate the triangle inequality", id="triangle"),
    pytest.param('<link name="flange"><inertial><origin xyz="0 0 0.01"/><mass value="0.2"/>'
                 '<inertia ixx="0.01"', '<link name="flange"><inertial><origin xyz="0 0 0.01"/><mass value="0"/>'
                 '<inertia ixx="0.01"', r"link 'flange': <inertial> has mass 0 kg but a non-zero inertia",
                 id="massless with inertia"),
])
def test_priors_that_cannot_be_physical_are_refused_naming_the_link(tmp_path, old, new, match):
    path = tmp_path / "bad.urdf"
    path.write_text(_with(arm_urdf(), old, new))
    with pytest.raises(ValueError, match=match) as info:
        from_urdf(path, base_link="base")
    assert str(path) in str(info.value)


def test_inertials_off_the_moving_bodies_are_not_checked(tmp_path):
    """A link fixed to the ground (or beyond the tip, or removed) never reaches the prior."""
    text = _with(arm_urdf(), '<link name="torso"><inertial><origin xyz="0 0 0.1"/><mass value="5.0"/>',
                 '<link name="torso"><inertial><origin xyz="0 0 0.1"/><mass value="-5.0"/>')
    path = tmp_path / "ground.urdf"
    path.write_text(text)
    assert from_urdf(path, base_link="base").n == 3  # torso is above the base: ground
    text = _with(arm_urdf(), '<origin xyz="0 0.02 0.05"/><mass value="1.0"/>',
                 '<origin xyz="0 0.02 0.05"/><mass value="-1.0"/>')
    path.write_text(text)
    assert from_urdf(path, base_link="base", remove_bodies=["tool"]).n == 3
    with pytest.raises(ValueError, match="link 'tool'"):
        from_urdf(path, base_link="base")


def _strip_inertial(text: str, name: str) -> str:
    import re

    out, k = re.subn(rf'(<link name="{name}">(?:<collision>.*?</collision>)?)<inertial>.*?</inertial>', r"\1", text)
    assert k == 1
    return out


def test_links_without_inertial_warn_or_refuse_where_they_carry_joints(tmp_path):
    path = tmp_path / "noinertial.urdf"
    # a middle link of the arm: its body would be massless yet it carries j3 -> refused, naming it
    path.write_text(_strip_inertial(arm_urdf(), "fore"))
    with pytest.raises(ValueError, match=r"link 'fore' \(moved by joint 'j2'\) has no <inertial>.*carries joints j3"):
        from_urdf(path, base_link="base")
    robot = from_urdf(path, base_link="base", remove_bodies=["fore"])  # said on purpose: accepted
    assert robot.model.inertias[2].mass == 0
    # the last link: its body keeps the mass of the flange, tool and finger fixed to it -> a warning naming it
    path.write_text(_strip_inertial(arm_urdf(), "wrist"))
    robot = from_urdf(path, base_link="base")
    note = [s for s in robot.notes if "'wrist'" in s]
    assert note and "no <inertial>" in note[0] and "1.3 kg" in note[0], robot.notes
    # a frame without mass, joined by a fixed joint (tool0, flange), is ordinary: no note
    path.write_text(_strip_inertial(arm_urdf(), "flange"))
    assert not [s for s in from_urdf(path, base_link="base").notes if "inertial" in s]


def test_locked_joints_are_named_with_the_reason(arm_path):
    robot = from_urdf(arm_path, base_link="base", lock_joints=["j3"])
    why = dict(robot.lock_reasons)
    assert why["finger_joint"] == "prismatic" and why["j3"] == "lock_joints"
    assert why["torso_joint"] == "outside the base_link..tip_link chain"
    assert any("locked joint 'finger_joint' (prismatic)" in s for s in robot.notes)
    text = robot.describe_joints()
    assert text.startswith("2 joints (j1, j2); locked:") and "finger_joint (prismatic) at 0.01" in text
    with pytest.raises(ValueError, match=r"drive_gain must have 2 entries .*locked: .*finger_joint \(prismatic\)"):
        from_urdf(arm_path, base_link="base", lock_joints=["j3"], drive_gain=[1.0, 1.0, 1.0])


def test_zero_limits_mean_unspecified_with_a_note(tmp_path, rng):
    """CAD exports write effort="0" velocity="0": no limit (inf), a note naming the joint, data accepted."""
    from benchmark.data.generic import load_table

    text = _with(arm_urdf(), '<joint name="j3" type="revolute"><parent link="fore"/><child link="wrist"/>'
                 '<origin xyz="0 0 0.3" rpy="0.1 0 0.2"/><axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="50" '
                 'velocity="2"/>', '<joint name="j3" type="revolute"><parent link="fore"/><child link="wrist"/>'
                 '<origin xyz="0 0 0.3" rpy="0.1 0 0.2"/><axis xyz="1 0 0"/><limit lower="0" upper="0" effort="0" '
                 'velocity="0"/>')
    path = tmp_path / "cad.urdf"
    path.write_text(text)
    robot = from_urdf(path, base_link="base")
    assert robot.qd_max[2] == np.inf and robot.tau_max[2] == np.inf and robot.q_min[2] == -np.inf
    assert np.isfinite(robot.qd_max[0]) and robot.tau_max[0] == 50.0
    note = [s for s in robot.notes if "'j3'" in s]
    assert note and "velocity='0'" in note[0] and "effort='0'" in note[0] and "unspecified" in note[0]
    # samples moving joint 3 at 3 rad/s with 80 Nm load fine (a 0 limit would have refused every row)
    T = 50
    t = np.arange(T) * 0.01
    q = np.column_stack([0.1 * np.sin(t), 0.1 * np.cos(t), 3.0 * t])
    qd = np.column_stack([0.1 * np.cos(t), -0.1 * np.sin(t), np.full(T, 3.0)])
    tau = np.column_stack([np.ones(T), np.ones(T), np.full(T, 80.0)])
    csv = tmp_path / "clip.csv"
    cols = ["t"] + [f"{p}{j}" for p in ("q", "qd", "tau") for j in (1, 2, 3)]
    np.savetxt(csv, np.column_stack([t, q, qd, tau]), delimiter=",", header=",".join(cols), comments="")
    clip, report = load_table(csv, robot)
    assert len(clip) == T and not report.dropped_rows
    # written back as 0 (unspecified) and read as unspecified again
    back = from_urdf(tmp_path / "back.urdf") if robot.to_urdf(tmp_path / "back.urdf") else None
    assert back is not None and back.tau_max[2] == np.inf and 'velocity="0"' in (tmp_path / "back.urdf").read_text()


# --- the Panda of example-robot-data, as published ------------------------------------------------------------------
def panda_urdf() -> Path:
    """Path of example-robot-data's panda.urdf; skip (with the reason) when the package is not installed, fail under
    ``CI=true`` (it is in the ``test`` extra)."""
    try:
        files = importlib.metadata.distribution("example-robot-data").files or []
    except importlib.metadata.PackageNotFoundError:
        files = None
    require(files is not None,
            "example-robot-data is not installed (pip install example-robot-data, in the 'test' extra)")
    found = [f for f in files if str(f).endswith("robots/panda_description/urdf/panda.urdf")]
    require(found, "example-robot-data has no robots/panda_description/urdf/panda.urdf")
    return Path(found[0].locate())


def test_panda_with_gripper_loads_as_published(tmp_path, rng):
    path = panda_urdf()
    robot = from_urdf(path)
    assert robot.n == 7 and robot.joint_names == [f"panda_joint{k}" for k in range(1, 8)]
    assert dict(robot.locked_joints) == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert np.allclose(robot.viscous, 0.003) and np.allclose(robot.coulomb, 0.0)
    # oracle: Pinocchio's own reduced model with the fingers locked closed
    full = pin.buildModelFromUrdf(str(path))
    ids = [full.getJointId(f"panda_finger_joint{k}") for k in (1, 2)]
    ref = pin.buildReducedModel(full, ids, pin.neutral(full))
    q, qd, qdd = states(7, rng, 10)
    data = ref.createData()
    expect = np.stack([pin.rnea(ref, data, q[k], qd[k], qdd[k]) for k in range(10)])
    assert np.allclose(robot.rnea(q, qd, qdd), expect, atol=1e-10)
    # the last body carries link7, the hand and both fingers; every body has a geometry box holding its COM
    assert np.isclose(robot.model.inertias[7].mass, 0.735522 + 0.73 + 2 * 0.015, atol=1e-4)
    boxes = robot.body_boxes
    assert boxes is not None and np.all(np.isfinite(boxes))
    coms = np.array([robot.model.inertias[j].lever for j in range(1, 8)])
    assert np.all(coms >= boxes[:, 0] - 0.02) and np.all(coms <= boxes[:, 1] + 0.02)
    # round trip: names and the TCP frame survive
    robot.to_urdf(tmp_path / "panda_back.urdf")
    back = from_urdf(tmp_path / "panda_back.urdf")
    assert back.link_names == robot.link_names
    d1, d2 = robot.model.createData(), back.model.createData()
    pin.framesForwardKinematics(robot.model, d1, q[0])
    pin.framesForwardKinematics(back.model, d2, q[0])
    tcp = "panda_hand_tcp"
    assert np.allclose(d1.oMf[robot.model.getFrameId(tcp)].homogeneous,
                       d2.oMf[back.model.getFrameId(tcp)].homogeneous, atol=1e-12)
    assert np.allclose(back.rnea(q, qd, qdd), expect, atol=1e-9)


def test_panda_arm_only_up_to_link8(rng):
    robot = from_urdf(panda_urdf(), tip_link="panda_link8")
    assert robot.n == 7 and robot.locked_joints == ()
    assert np.isclose(robot.model.inertias[7].mass, 0.735522, atol=1e-4)  # no hand, no fingers
    assert {c for _, _, c in robot.fixed_links} == {"panda_link8"}


# --- link boxes from coal geometry ----------------------------------------------------------------------------------
#: mesh vertices [m] exactly representable in float32 (assimp's precision), so the boxes are exact
MESH_V = np.array([[-0.0625, 0.125, -0.25], [0.1875, -0.03125, 0.5], [0.0, 0.25, 0.0625],
                   [-0.125, -0.0625, 0.375], [0.03125, 0.09375, -0.125], [0.25, 0.0, 0.1875]])


def _write_meshes(folder: Path) -> None:
    tris = MESH_V.reshape(2, 3, 3)
    with open(folder / "m_bin.stl", "wb") as f:  # binary STL: 80-byte header, count, 50 bytes per triangle
        f.write(b"\0" * 80 + np.uint32(len(tris)).tobytes())
        for t in tris:
            f.write(np.array([0, 0, 1], "<f4").tobytes() + t.astype("<f4").tobytes() + b"\0\0")
    ascii_tris = "".join("facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {a} {b} {c}\n" for a, b, c in t)
                         + "endloop\nendfacet\n" for t in tris.tolist())
    (folder / "m_ascii.stl").write_text(f"solid m\n{ascii_tris}endsolid m\n")
    (folder / "m.obj").write_text("".join(f"v {a} {b} {c}\n" for a, b, c in MESH_V.tolist()) + "f 1 2 3\nf 4 5 6\n")
    (folder / "m.ply").write_text("ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\n"
                                  "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
                                  "end_header\n" + "".join(f"{a} {b} {c}\n" for a, b, c in MESH_V.tolist())
                                  + "3 0 1 2\n3 3 4 5\n")
    (folder / "broken.stl").write_text("not a mesh")


def _one_link(tmp_path: Path, geometry: str) -> Path:
    """A one-joint arm whose moving link carries ``geometry`` (collision / visual elements)."""
    path = tmp_path / "one.urdf"
    path.write_text(f'<robot name="one">{link("base", 0.0)}<link name="l1">{geometry}'
                    f'{INERTIAL.format(c="0 0 0.1", m=1.0, i=0.01)}</link>'
                    + joint("j1", "base", "l1", axis="0 0 1") + "</robot>")
    return path


@pytest.mark.parametrize("mesh", ["m_bin.stl", "m_ascii.stl", "m.obj", "m.ply"])
def test_mesh_box_is_the_box_of_its_vertices(tmp_path, mesh):
    """Known answer: a mesh at the link origin, scaled, gives the box of its scaled vertices exactly (the old
    hand-written parser read STL and OBJ only; coal reads every format assimp does, PLY here)."""
    _write_meshes(tmp_path)
    scale = np.array([2.0, 0.5, -1.0])
    path = _one_link(tmp_path, f'<collision><geometry><mesh filename="{mesh}" scale="2 0.5 -1"/></geometry>'
                               '</collision>')
    box = from_urdf(path).body_boxes[0]
    v = MESH_V * scale
    assert np.array_equal(box, np.stack([v.min(axis=0), v.max(axis=0)]))


def test_link_box_matches_pinocchio_geometry_placements(tmp_path):
    """Oracle: Pinocchio's own URDF geometry (``buildGeomFromUrdf``: the same coal shapes, its placements) gives
    the same box, to rounding, for a mesh and primitives under rotated origins."""
    _write_meshes(tmp_path)
    rot = '<origin xyz="0.01 -0.02 0.03" rpy="0.3 -0.2 0.1"/>'
    geometry = (f'<collision>{rot}<geometry><mesh filename="{tmp_path / "m_bin.stl"}"/></geometry></collision>'
                '<collision><origin xyz="0 0.3 0" rpy="0 1.0 0"/><geometry><cylinder radius="0.05" length="0.4"/>'
                '</geometry></collision><collision><origin xyz="0.2 0 0"/><geometry><box size="0.1 0.2 0.3"/>'
                '</geometry></collision><collision><geometry><sphere radius="0.07"/></geometry></collision>')
    path = _one_link(tmp_path, geometry)
    box = from_urdf(path).body_boxes[0]
    model = pin.buildModelFromUrdf(str(path))
    geom = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION)
    assert geom.ngeoms == 4
    pts = []
    for obj in geom.geometryObjects:
        obj.geometry.computeLocalAABB()
        lo, hi = np.asarray(obj.geometry.aabb_local.min_), np.asarray(obj.geometry.aabb_local.max_)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        pts.append(corners @ np.asarray(obj.placement.rotation).T + np.asarray(obj.placement.translation))
    pts = np.vstack(pts)
    assert np.allclose(box, np.stack([pts.min(axis=0), pts.max(axis=0)]), rtol=0, atol=1e-12)


def test_missing_or_broken_meshes_are_skipped_and_visual_is_the_fallback(tmp_path):
    """A mesh that is absent or unreadable gives no box (as the published UR10e, which ships without meshes); a
    link whose collision shapes give none falls back to its visual shapes."""
    _write_meshes(tmp_path)
    none = ('<collision><geometry><mesh filename="package://nowhere/m.stl"/></geometry></collision>'
            '<collision><geometry><mesh filename="broken.stl"/></geometry></collision>')
    assert from_urdf(_one_link(tmp_path, none)).body_boxes is None
    visual = '<visual><origin xyz="0 0 0.5"/><geometry><sphere radius="0.1"/></geometry></visual>'
    box = from_urdf(_one_link(tmp_path, none + visual)).body_boxes[0]
    assert np.allclose(box, [[-0.1, -0.1, 0.4], [0.1, 0.1, 0.6]], rtol=0, atol=1e-15)
    both = visual + '<collision><geometry><mesh filename="m.obj"/></geometry></collision>'
    assert np.array_equal(from_urdf(_one_link(tmp_path, both)).body_boxes[0],
                          np.stack([MESH_V.min(axis=0), MESH_V.max(axis=0)]))  # collision first, visual unused
    with pytest.raises(ValueError, match=r"<box size='0.1 0.2'>: a box size is 3 numbers"):
        from_urdf(_one_link(tmp_path, '<collision><geometry><box size="0.1 0.2"/></geometry></collision>'))


def test_ur10e_without_meshes_loads_its_primitive_box(ur10e_urdf):
    boxes = from_urdf(ur10e_urdf).body_boxes
    assert boxes is not None and np.all(np.isnan(boxes[:5])) and np.all(np.isfinite(boxes[5]))
