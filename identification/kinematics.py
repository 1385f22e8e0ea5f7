"""Joint kinematics shared by the model builders, the regressor and the URDF writer: the revolute joint types
supported, a joint's axis, the serial-chain check and Craig's modified DH transform.

A leaf module (numpy and Pinocchio only): :mod:`identification.robot`, :mod:`identification.regressor`,
:mod:`identification.urdf`, :mod:`identification.urdf_writer` and :mod:`identification.cura6` import it, it
imports none of them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

#: Pinocchio joint models of a revolute joint (the only joint kind of an arm here)
REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def check_serial_revolute(model: pin.Model, source: str) -> None:
    """``ValueError`` naming ``source`` and the first joint that is not revolute or breaks the serial chain."""
    for j in range(1, model.njoints):
        if model.parents[j] != j - 1:
            raise ValueError(f"{source}: joint {model.names[j]!r} is not a serial chain (parent {model.parents[j]}); "
                             "choose the arm with tip_link=... or lock the other joints with lock_joints=...")
        short = model.joints[j].shortname()
        if short not in REVOLUTE_JOINTS:
            raise ValueError(f"{source}: joint {model.names[j]!r} is {short}; only revolute joints are supported "
                             "(lock it with lock_joints=... or lock_non_revolute=True)")


def joint_axis(model: pin.Model, j: int) -> np.ndarray:
    """Unit axis (in the joint frame) of revolute joint ``j`` (1-based Pinocchio index)."""
    jm = model.joints[j]
    short = jm.shortname()
    if short == "JointModelRX":
        return np.array([1.0, 0.0, 0.0])
    if short == "JointModelRY":
        return np.array([0.0, 1.0, 0.0])
    if short == "JointModelRZ":
        return np.array([0.0, 0.0, 1.0])
    if short == "JointModelRevoluteUnaligned":
        return np.asarray(jm.extract().axis, dtype=float).copy()
    raise ValueError(f"joint {model.names[j]!r} ({short}) is not a revolute joint")



def mdh_placement(alpha: float, a: float, d: float, theta_offset: float) -> pin.SE3:
    """Craig's modified DH transform ``RotX(alpha) TransX(a) RotZ(theta_offset) TransZ(d)`` (angles in rad)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ct, st = math.cos(theta_offset), math.sin(theta_offset)
    rz = np.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1]])
    p = np.array([a, 0.0, 0.0]) + rx @ np.array([0.0, 0.0, d])
    return pin.SE3(rx @ rz, p)
