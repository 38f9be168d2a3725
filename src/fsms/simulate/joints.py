"""What each micro joint does in a simulation: one mode name per joint, validated.

A leaf of :mod:`fsms.simulate`: the engine and the scenarios both read it.
"""

from __future__ import annotations

from ..errors import InputError
from ..model.compile import NumericModel

__all__ = ["JOINT_MODES", "normalize_joints"]

JOINT_MODES = ("free", "locked", "torque", "prescribed")


def normalize_joints(model: NumericModel, joints) -> list[str]:
    """One mode name per micro joint, validated."""
    nl = model.n_links
    if joints is None:
        joints = "free"
    items = [joints] * nl if isinstance(joints, str) else list(joints)
    if len(items) != nl:
        raise InputError(f"joints has the wrong length; expected {nl} modes (one per joint), "
                         f"got {len(items)}")
    for j, mode in enumerate(items):
        if mode not in JOINT_MODES:
            raise InputError(f"unknown joint mode {mode!r} for joint {j + 1}; expected "
                             f"{', '.join(JOINT_MODES)}")
    return list(items)
