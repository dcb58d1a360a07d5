"""Controller parameters by name or by group, checked against the FMU's own variable list.

Groups are the paper's (Results, Tuning of Control Parameters): one common posture gain for the rotations
of each gain group of `modelDescription/gain_groups.csv` (trunk_neck, upper = arms, lower = legs), and the
force gains per contact (hand_r, hand_l, foot_r, foot_l, or the groups hands, feet, contacts).

    posture.kp.trunk_neck   -> posture.kp.<every rotation whose gain_group is trunk_neck>
    force.ki.feet           -> force.ki.foot_r, force.ki.foot_l
    posture.kp.neck.rotation, force.kp.hand_r, sigmoid.S -> themselves
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from modelDescription.tables import default_tables

POSTURE_TERMS = ("kp", "ki", "kd", "target")
FORCE_TERMS = ("kp", "ki", "kd", "target")
GROUP_ALIASES = {"arms": "upper", "legs": "lower", "neck_trunk": "trunk_neck"}
FORCE_GROUPS = {"hands": ("hand_r", "hand_l"), "feet": ("foot_r", "foot_l"),
                "contacts": ("hand_r", "hand_l", "foot_r", "foot_l")}


class ParameterError(ValueError):
    """An unknown parameter or group; the message names it."""


def groups() -> dict[str, list[str]]:
    """Posture gain group -> its rotations, from joints.csv."""
    joints = default_tables().joints
    return {g: list(joints.loc[joints["gain_group"] == g, "name"]) for g in joints["gain_group"].unique()}


@lru_cache(maxsize=8)
def fmu_parameters(fmu_path: Path) -> dict[str, float]:
    """The FMU's Real parameters and their start values (from its modelDescription.xml)."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path), validate=False)
    return {v.name: float(v.start) for v in md.modelVariables
            if v.causality == "parameter" and v.type == "Real" and v.start is not None}


def expand(name: str, fmu_path: Path, key: str | None = None) -> list[str]:
    """The FMU parameters a name stands for; `key` (the config key) is named in errors."""
    known = fmu_parameters(fmu_path)
    parts = name.split(".")
    members: list[str] | None = None
    if len(parts) == 3 and parts[0] == "posture" and parts[1] in POSTURE_TERMS:
        group = GROUP_ALIASES.get(parts[2], parts[2])
        table = groups()
        if group in table:
            members = [f"posture.{parts[1]}.{rotation}" for rotation in table[group]]
    if len(parts) == 3 and parts[0] == "force" and parts[1] in FORCE_TERMS and parts[2] in FORCE_GROUPS:
        members = [f"force.{parts[1]}.{contact}" for contact in FORCE_GROUPS[parts[2]]]
    members = members or [name]
    missing = [m for m in members if m not in known]
    if missing:
        where = f"'{key}': " if key else ""
        raise ParameterError(
            f"{where}'{name}' is not a Real parameter of {fmu_path.name} nor a group (groups: "
            f"posture.<kp|ki|kd>.<{'|'.join(groups())}|arms|legs>, force.<kp|ki|kd|target>."
            f"<{'|'.join(FORCE_GROUPS)}>; names: posture.kp.<rotation>, force.kp.<contact>, sigmoid.S, ...)")
    return members


def default_value(name: str, fmu_path: Path) -> float:
    """A parameter's (or group's first member's) start value in the FMU."""
    return fmu_parameters(fmu_path)[expand(name, fmu_path)[0]]
