"""What each micro joint does in a simulation: one *condition* per joint, validated.

A leaf of :mod:`fsms.simulate`: the engine and the scenarios both read it. ("Mode" is a beam
mode; a joint has a condition: free, locked, torque-driven or prescribed.)
"""

from __future__ import annotations

from ..errors import InputError
from ..model.compile import NumericModel

__all__ = ["JOINT_CONDITIONS", "normalize_joints"]

#: what a micro joint does during a simulation
JOINT_CONDITIONS = ("free", "locked", "torque", "prescribed")


def normalize_joints(model: NumericModel, joints) -> list[str]:
    """One joint condition per micro joint, validated."""
    nl = model.n_links
    if joints is None:
        joints = "free"
    items = [joints] * nl if isinstance(joints, str) else list(joints)
    if len(items) != nl:
        raise InputError(f"joints has the wrong length; expected {nl} conditions (one per "
                         f"joint), got {len(items)}")
    for j, condition in enumerate(items):
        if condition not in JOINT_CONDITIONS:
            raise InputError(f"unknown joint condition {condition!r} for joint {j + 1}; "
                             f"expected {', '.join(JOINT_CONDITIONS)}")
    return list(items)
