"""Generate the FMU interface from the tables: modelDescription.xml, the C header, the documentation.

    python -m modelDescription.generate --out DIR [--muscles CSV]

writes DIR/modelDescription.xml, DIR/model_variables.h (value references, counts, names and default
parameter values for fmu_src/instance.c) and DIR/documentation/index.html. The FMI 3.0 files come
from the same list (modelDescription/fmi3.py). The variable list is defined
once, here (`variable_list`), from the tables read by `modelDescription.tables`; nothing about it is
written by hand anywhere else.

Value references are unique across all types (so a Real and an Integer never share one) and are
assigned block by block in the order of `variable_list`; the per-muscle activations come last so the
references of everything else do not depend on the muscle table.
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import os
import tomllib
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from modelDescription import documentation
from modelDescription.tables import (BOX_COMPONENTS, NODE_COORDS, NODES_PER_BODY, SIGMOID_B, SIGMOID_S,
                                     Tables, load_tables)
from modelDescription.version import MODEL_VERSION

MODEL_IDENTIFIER = "MuscleController"
# Largest muscle table file the FMU reads (bytes): 16 MiB is over 100 times the 218-muscle table
# and keeps a wrong path (a device, a huge log file) from exhausting the importer's memory.
MUSCLE_TABLE_MAX_BYTES = 16 * 2**20
PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def generation_tool() -> str:
    """Tool name and version for the generationTool attribute (the project's package version)."""
    project = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["project"]
    return f"{project['name']} {project['version']} (modelDescription.generate)"


def generation_time() -> str:
    """UTC generation time; SOURCE_DATE_EPOCH (reproducible builds) overrides the clock."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    now = (datetime.datetime.fromtimestamp(int(epoch), datetime.timezone.utc) if epoch
           else datetime.datetime.now(datetime.timezone.utc))
    return now.strftime("%Y-%m-%dT%H:%M:%SZ")

# Enumerated parameters (mode, input_mode, force_mode): items (name, value, description), values from 1 as
# is customary in FMI. They are Integer variables (FMI 3.0: Int32), not FMI Enumerations, because libcosim
# and Ecos ignore FMI 2.0 Enumeration variables; the item names and values are in the description of the
# declared type, "<value> = <name>: <meaning>" separated by "; ", and in the variable's own description
# (docs/design.md), so that a master maps names to values from the model description
# (cosim.core.parameters.parameter_items).
ENUMERATIONS = {
    "ControlMode": [
        ("none", 1, "no control, all activations 0 (cadaver)"),
        ("posture", 2, "posture control only, Eq. 1-2 (relaxed volunteer)"),
        ("total", 3, "posture and reaction-force control, Eq. 1-5 (braced volunteer)"),
    ],
    "InputMode": [
        ("angles", 1, "joint angles are read from the joint.* inputs"),
        ("nodes", 2, "joint angles are computed from three nodes per body part (node.* inputs, paper steps 1-5)"),
    ],
    "ForceMode": [
        ("direct", 1, "reaction forces are read from the force.* inputs"),
        ("box", 2, "reaction forces are computed from elastic-box deformations (box.* inputs, Eq. A1/A2)"),
    ],
    "ActivationDynamics": [
        ("off", 1, "activation = excitation (the paper: muscles act instantly)"),
        ("first_order", 2, "first-order activation dynamics with activation.tau_act / activation.tau_deact"),
    ],
}

# Physiology beyond the paper (docs/design.md, "Neural delay and activation dynamics").
# Delays default to 0 (the paper's controller acts instantly); literature values are in the
# `physiological` scenario set (cosim/studies/sets.py), not in the defaults.
DELAY_BUFFER_LENGTH = 4096
# Activation and deactivation time constants: 10 ms and 40 ms, Thelen DG (2003) Adjustment of muscle
# mechanics model parameters to simulate dynamic contractions in older adults. J Biomech Eng 125:70-77.
TAU_ACT_S = 0.010
TAU_DEACT_S = 0.040


def items_description(items: list[tuple[str, int, str]]) -> str:
    """The description of an enumerated parameter's declared type: "1 = none: ...; 2 = posture: ..."."""
    return "; ".join(f"{value} = {name}: {meaning}" for name, value, meaning in items)


def items_summary(type_name: str) -> str:
    """Short form for the variable's own description: "1 = none, 2 = posture, 3 = total"."""
    return ", ".join(f"{value} = {name}" for name, value, _ in ENUMERATIONS[type_name])


LOG_CATEGORIES = [
    ("logStatusError", "errors: bad calls, bad values, bad tables, degenerate nodes (on unless disabled)"),
    ("logStatusWarning", "warnings (on unless disabled)"),
    ("logCalls", "one message per FMI function call (off unless enabled)"),
]

UNITS = {  # name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
    "1": {},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "1/rad": {"rad": -1},
    "1/(rad.s)": {"rad": -1, "s": -1},
    "s/rad": {"s": 1, "rad": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "1/N": {"kg": -1, "m": -1, "s": 2},
    "1/(N.s)": {"kg": -1, "m": -1, "s": 1},
    "s/N": {"kg": -1, "m": -1, "s": 3},
    "m": {"m": 1},
    "m2": {"m": 2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
}


@dataclass
class Block:
    """A contiguous run of value references of one kind (one C macro pair MC_VR_<key>_BASE/_COUNT)."""

    key: str                       # C macro stem, e.g. JOINT -> MC_VR_JOINT_BASE
    type: str                      # Real | Integer | Boolean | String
    causality: str
    variability: str
    names: list[str]
    unit: str | None = None
    descriptions: list[str] = field(default_factory=list)
    starts: list | None = None     # parameter/input start values
    initial: str | None = None
    declared_type: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    base: int = 0


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    return repr(float(x))


def variable_list(t: Tables) -> list[Block]:
    """Every FMU variable, block by block, in value-reference order."""
    joints = t.joint_names
    forces = t.force_names
    jrows = list(t.joints.itertuples())
    frows = list(t.forces.itertuples())
    kp, ki, kd = t.default_gains()
    gain_src = "paper, Results, Tuning of Control Parameters"

    def jdesc(fmt: str) -> list[str]:
        return [fmt.format(j=r.name, pos=r.positive_motion, neg=r.negative_motion, prox=r.proximal, dist=r.distal)
                for r in jrows]

    blocks = [
        Block("JOINT", "Real", "input", "continuous", [f"joint.{j}" for j in joints], "rad",
              jdesc("joint angle {j}: + = {pos}, - = {neg} (used when input_mode = angles)"), [0.0] * 36),
        Block("FORCE", "Real", "input", "continuous", [f"force.{h}" for h in forces], "N",
              [f"reaction force at the {r.contact} (used when force_mode = direct)" for r in frows], [0.0] * 4),
        Block("NODE", "Real", "input", "continuous", t.node_input_names(), "m",
              [f"global {c} coordinate of node {k} of body part {b} (used when input_mode = nodes; frame: "
               f"origin node 1, X along node 2 - node 1, Z = X x (node 3 - node 1))"
               for b in t.bodies for k in range(1, NODES_PER_BODY + 1) for c in NODE_COORDS],
              [0.0] * (len(t.bodies) * 9)),
        Block("BOX", "Real", "input", "continuous", t.box_input_names(), "m",
              [f"{'axial deformation (perpendicular to the contact surface)' if c == 'axial' else c.replace('_', ' ') + ' deformation'}"
               f" of the elastic box at {h} (used when force_mode = box)" for h in forces for c in BOX_COMPONENTS],
              [0.0] * 12),
        Block("POSTURE_U", "Real", "output", "discrete", [f"posture.u.{j}" for j in joints], "1",
              jdesc("posture PID control signal u_j of {j} (Eq. 1)"), initial="calculated"),
        Block("FORCE_V", "Real", "output", "discrete", [f"force.v.{h}" for h in forces], "1",
              [f"force PID control signal v_h of {h} (Eq. 3)" for h in forces], initial="calculated"),
        Block("POSTURE_ANGLE", "Real", "output", "discrete", [f"posture.angle.{j}" for j in joints], "rad",
              jdesc("joint angle of {j} the controller used in the last step (from joint.* or from nodes)"),
              initial="calculated"),
        Block("FORCE_MEASURED", "Real", "output", "discrete", [f"force.measured.{h}" for h in forces], "N",
              [f"reaction force at {h} the controller used in the last step (from force.* or from boxes)"
               for h in forces], initial="calculated"),
        Block("POSTURE_KP", "Real", "parameter", "tunable", [f"posture.kp.{j}" for j in joints], "1/rad",
              [f"posture P gain of {r.name} (default: {gain_src}, group {r.gain_group})" for r in jrows],
              list(kp), initial="exact"),
        Block("POSTURE_KI", "Real", "parameter", "tunable", [f"posture.ki.{j}" for j in joints], "1/(rad.s)",
              [f"posture I gain of {r.name} (default 0: {gain_src})" for r in jrows], list(ki), initial="exact"),
        Block("POSTURE_KD", "Real", "parameter", "tunable", [f"posture.kd.{j}" for j in joints], "s/rad",
              [f"posture D gain of {r.name} (default 0: {gain_src})" for r in jrows], list(kd), initial="exact"),
        Block("POSTURE_TARGET", "Real", "parameter", "tunable", [f"posture.target.{j}" for j in joints], "rad",
              jdesc("target angle of {j}, used when posture.target_from_initial = false"), [0.0] * 36,
              initial="exact"),
        Block("FORCE_KP", "Real", "parameter", "tunable", [f"force.kp.{h}" for h in forces], "1/N",
              [f"force P gain of {h} (default: {gain_src})" for h in forces], list(t.forces["kp"]), initial="exact"),
        Block("FORCE_KI", "Real", "parameter", "tunable", [f"force.ki.{h}" for h in forces], "1/(N.s)",
              [f"force I gain of {h} (default: {gain_src})" for h in forces], list(t.forces["ki"]), initial="exact"),
        Block("FORCE_KD", "Real", "parameter", "tunable", [f"force.kd.{h}" for h in forces], "s/N",
              [f"force D gain of {h} (default: {gain_src})" for h in forces], list(t.forces["kd"]), initial="exact"),
        Block("FORCE_TARGET", "Real", "parameter", "tunable", [f"force.target.{h}" for h in forces], "N",
              [f"target reaction force at {h} (default: paper, Reaction Force Control: 300 N per hand, "
               f"400 N per foot)" for h in forces], list(t.forces["target_N"]), initial="exact"),
        Block("SIGMOID_S", "Real", "parameter", "tunable", ["sigmoid.S"], "1",
              ["sigmoid slope S of Eq. 2 (default 9.19: paper, posture control)"], [SIGMOID_S], initial="exact"),
        Block("SIGMOID_B", "Real", "parameter", "tunable", ["sigmoid.B"], "1",
              ["sigmoid offset B of Eq. 2 (default 4.60: paper, posture control)"], [SIGMOID_B], initial="exact"),
        Block("BOX_E", "Real", "parameter", "fixed", [f"box.{h}.E" for h in forces], "Pa",
              [f"Young's modulus of the elastic box at {h} (Eq. A1/A2; default: 2 MPa rubber-like pad, forces.csv)"
               for h in forces], list(t.forces["box_E_Pa"]), initial="exact", minimum=0.0),
        Block("BOX_A", "Real", "parameter", "fixed", [f"box.{h}.A" for h in forces], "m2",
              [f"contact-surface area of the elastic box at {h} (default 50 mm x 50 mm, forces.csv)" for h in forces],
              list(t.forces["box_A_m2"]), initial="exact", minimum=0.0),
        Block("BOX_L", "Real", "parameter", "fixed", [f"box.{h}.l" for h in forces], "m",
              [f"original length of the elastic box at {h} perpendicular to the contact surface (default 20 mm, "
               f"forces.csv)" for h in forces], list(t.forces["box_l_m"]), initial="exact", minimum=0.0),
        Block("MODE", "Integer", "parameter", "fixed", ["mode"], None,
              [f"control mode: {items_summary('ControlMode')} (paper, Validation: cadaver, relaxed, braced)"], [3],
              initial="exact", declared_type="ControlMode"),
        Block("INPUT_MODE", "Integer", "parameter", "fixed", ["input_mode"], None,
              [f"source of the joint angles: {items_summary('InputMode')} (joint.* or node.* inputs)"], [1],
              initial="exact", declared_type="InputMode"),
        Block("FORCE_MODE", "Integer", "parameter", "fixed", ["force_mode"], None,
              [f"source of the reaction forces: {items_summary('ForceMode')} (force.* inputs or box.* "
               "deformations)"], [1], initial="exact", declared_type="ForceMode"),
        Block("JOINT_AXIS", "Integer", "parameter", "fixed", [f"joint.{j}.axis" for j in joints], None,
              jdesc("component (0 = x, 1 = y, 2 = z) of the {prox}->{dist} rotation vector that is joint angle {j} "
                    "in nodes mode"), list(t.joint_axis_index.tolist()), initial="exact", minimum=0, maximum=2),
        Block("JOINT_SIGN", "Integer", "parameter", "fixed", [f"joint.{j}.sign" for j in joints], None,
              jdesc("sign (+1 or -1) applied to the rotation-vector component that is joint angle {j} in nodes mode"),
              [int(s) for s in t.joint_sign], initial="exact", minimum=-1, maximum=1),
        Block("TARGET_FROM_INITIAL", "Boolean", "parameter", "fixed", ["posture.target_from_initial"], None,
              ["true: posture targets are the joint angles at the end of initialization (paper: keep the initial "
               "posture); false: use posture.target.*"], [True], initial="exact"),
        Block("DELAY_POSTURE", "Real", "parameter", "fixed", ["delay.posture"], "s",
              ["neural delay of the joint-angle error path: step n uses the joint angles recorded at the latest "
               "communication point <= t_n - delay.posture (default 0: the paper, no delay)"], [0.0],
              initial="exact", minimum=0.0),
        Block("DELAY_FORCE", "Real", "parameter", "fixed", ["delay.force"], "s",
              ["neural delay of the reaction-force path: step n uses the reaction forces recorded at the latest "
               "communication point <= t_n - delay.force (default 0: the paper, no delay)"], [0.0],
              initial="exact", minimum=0.0),
        Block("DELAY_BUFFER_LENGTH", "Integer", "parameter", "fixed", ["delay.buffer_length"], None,
              ["samples of input history kept for the delays (allocated at initialization only when a delay is "
               "set); it must cover the longest delay at the importer's step size: >= delay / h + 2"],
              [DELAY_BUFFER_LENGTH], initial="exact", minimum=2),
        Block("ACTIVATION_DYNAMICS", "Integer", "parameter", "fixed", ["activation.dynamics"], None,
              [f"activation dynamics: {items_summary('ActivationDynamics')} (first_order: a_(n+1) = u_n + (a_n - u_n) "
               "exp(-h/tau), tau = activation.tau_act when u_n > a_n, else activation.tau_deact)"], [1],
              initial="exact", declared_type="ActivationDynamics"),
        Block("TAU_ACT", "Real", "parameter", "fixed", ["activation.tau_act"], "s",
              ["activation time constant of the first-order dynamics (default 10 ms: Thelen 2003, J Biomech Eng "
               "125:70-77)"], [TAU_ACT_S], initial="exact", minimum=0.0),
        Block("TAU_DEACT", "Real", "parameter", "fixed", ["activation.tau_deact"], "s",
              ["deactivation time constant of the first-order dynamics (default 40 ms: Thelen 2003, J Biomech Eng "
               "125:70-77)"], [TAU_DEACT_S], initial="exact", minimum=0.0),
        Block("MUSCLE_TABLE", "String", "parameter", "fixed", ["muscle_table"], None,
              ["path or file: URI of a muscle table (muscles.csv format, same muscle names in the same order; a "
               f"regular file of at most {MUSCLE_TABLE_MAX_BYTES} bytes = {MUSCLE_TABLE_MAX_BYTES >> 20} MiB, numbers "
               "with a '.' decimal point whatever the process locale); empty = the FMU's resources/muscles.csv"],
              [""], initial="exact"),
        Block("ACTIVATION", "Real", "output", "discrete", [f"activation.{m}" for m in t.muscle_names], "1",
              [f"activation level of muscle {m} in [0, 1]: the excitation (Eq. 2 in posture mode, Eq. 5 in total "
               f"mode, clamped), passed through the activation dynamics when activation.dynamics = first_order"
               for m in t.muscle_names], initial="calculated", minimum=0.0, maximum=1.0),
        Block("EXCITATION", "Real", "output", "discrete", [f"excitation.{m}" for m in t.muscle_names], "1",
              [f"neural excitation of muscle {m} in [0, 1] (the clamped sum of Eq. 5, before the activation "
               f"dynamics; equal to activation.{m} when activation.dynamics = off)"
               for m in t.muscle_names], initial="calculated", minimum=0.0, maximum=1.0),
    ]
    vr = 0
    for b in blocks:
        b.base = vr
        vr += len(b.names)
        assert not b.descriptions or len(b.descriptions) == len(b.names), b.key
        assert b.starts is None or len(b.starts) == len(b.names), b.key
    return blocks


def variable_attributes(b: Block, k: int) -> dict[str, str]:
    """Name, value reference, description, causality, variability and initial of variable k of block b
    (the same in the FMI 2.0 and the FMI 3.0 description)."""
    attrs = {"name": b.names[k], "valueReference": str(b.base + k)}
    if b.descriptions:
        attrs["description"] = b.descriptions[k]
    attrs["causality"] = b.causality
    attrs["variability"] = b.variability
    if b.initial:
        attrs["initial"] = b.initial
    return attrs


def value_attributes(b: Block, k: int) -> dict[str, str]:
    """Declared type, unit, min, max and start of variable k of block b, as XML attribute values (FMI 2.0 puts
    them on the type element, FMI 3.0 on the variable)."""
    attrs: dict[str, str] = {}
    if b.declared_type:
        attrs["declaredType"] = b.declared_type
    if b.unit:
        attrs["unit"] = b.unit
    if b.minimum is not None:
        attrs["min"] = _fmt(int(b.minimum) if b.type == "Integer" else b.minimum)
    if b.maximum is not None:
        attrs["max"] = _fmt(int(b.maximum) if b.type == "Integer" else b.maximum)
    if b.starts is not None:
        s = b.starts[k]
        attrs["start"] = s if b.type == "String" else _fmt(int(s) if b.type == "Integer"
                                                           else (bool(s) if b.type == "Boolean" else s))
    return attrs


def model_guid(t: Tables) -> str:
    """A GUID that changes whenever the interface or a default changes (hash of the generated list)."""
    h = hashlib.sha256()
    for b in variable_list(t):
        h.update(repr((b.key, b.type, b.causality, b.variability, b.names, b.starts, b.base)).encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


# ----------------------------------------------------------------------------------------------------------------
# modelDescription.xml
# ----------------------------------------------------------------------------------------------------------------

def model_description_xml(t: Tables, source_files: list[str]) -> bytes:
    blocks = variable_list(t)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": MODEL_IDENTIFIER,
        "guid": model_guid(t),
        "description": f"Active-muscle controller for occupant crash-safety simulation ({t.n_muscles} muscles, "
                       f"36 joint rotations, 4 reaction forces) after the paper \u201c{documentation.PAPER_TITLE}\u201d",
        "author": documentation.AUTHOR,
        "version": MODEL_VERSION,
        "copyright": documentation.COPYRIGHT,
        "license": documentation.LICENSE,
        "generationTool": generation_tool(),
        "generationDateAndTime": generation_time(),
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0",
    })
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_IDENTIFIER,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    files = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(files, "File", {"name": name})

    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in UNITS.items():
        u = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in exps.items()})

    types = ET.SubElement(root, "TypeDefinitions")
    for name, items in ENUMERATIONS.items():
        values = [value for _, value, _ in items]
        st = ET.SubElement(types, "SimpleType", {"name": name, "description": items_description(items)})
        ET.SubElement(st, "Integer", {"min": str(min(values)), "max": str(max(values))})

    cats = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": desc})

    ET.SubElement(root, "DefaultExperiment", {"startTime": "0", "stopTime": "1", "stepSize": "0.001"})

    mv = ET.SubElement(root, "ModelVariables")
    outputs: list[int] = []
    index = 0
    for b in blocks:
        for k, name in enumerate(b.names):
            index += 1
            sv = ET.SubElement(mv, "ScalarVariable", variable_attributes(b, k))
            tattrs = value_attributes(b, k)
            ET.SubElement(sv, b.type, tattrs)
            if b.causality == "output":
                outputs.append(index)

    ms = ET.SubElement(root, "ModelStructure")
    out = ET.SubElement(ms, "Outputs")
    for i in outputs:
        # No direct feedthrough: an output changes only in fmi2DoStep, from the inputs sampled at its start.
        ET.SubElement(out, "Unknown", {"index": str(i), "dependencies": ""})
    init = ET.SubElement(ms, "InitialUnknowns")
    for i in outputs:
        ET.SubElement(init, "Unknown", {"index": str(i)})  # depends on the inputs and parameters at initialization

    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


# ----------------------------------------------------------------------------------------------------------------
# C header
# ----------------------------------------------------------------------------------------------------------------

def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_array(ctype: str, name: str, values: list, fmt=str, per_line: int = 6) -> str:
    items = [fmt(v) for v in values]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return f"static const {ctype} {name}[{len(values)}] = {{\n    " + ",\n    ".join(lines) + "\n};\n"


def c_header(t: Tables, csv_name: str) -> str:
    blocks = variable_list(t)
    body_index = {b: i for i, b in enumerate(t.bodies)}
    out = [
        "/* Generated by modelDescription/generate.py from the tables in modelDescription/ -- do not edit. */",
        f"/* Muscle table: {csv_name} ({t.n_muscles} muscles). */",
        "#ifndef MODEL_VARIABLES_H",
        "#define MODEL_VARIABLES_H",
        "",
        f"#define MC_MODEL_IDENTIFIER {_c_str(MODEL_IDENTIFIER)}",
        f"#define MC_GUID {_c_str(model_guid(t))}",
        f"#define MC_N_JOINTS {len(t.joint_names)}",
        f"#define MC_N_FORCES {len(t.force_names)}",
        f"#define MC_N_BODIES {len(t.bodies)}",
        f"#define MC_N_BOX_COMPONENTS {len(BOX_COMPONENTS)}",
        f"#define MC_N_MUSCLES {t.n_muscles}",
        f"#define MC_MUSCLE_TABLE_MAX_BYTES {MUSCLE_TABLE_MAX_BYTES}u",
        "",
        "/* Value-reference blocks: references BASE .. BASE + COUNT - 1, unique across all types. */",
    ]
    for b in blocks:
        out.append(f"#define MC_VR_{b.key}_BASE {b.base}u")
        out.append(f"#define MC_VR_{b.key}_COUNT {len(b.names)}u")
    out.append(f"#define MC_VR_END {blocks[-1].base + len(blocks[-1].names)}u")
    out.append("")
    out.append("/* Values of the enumerated Integer parameters (descriptions of their declared types). */")
    for ename, items in ENUMERATIONS.items():
        prefix = {"ControlMode": "MODE", "InputMode": "INPUT_MODE", "ForceMode": "FORCE_MODE",
                  "ActivationDynamics": "ACTIVATION_DYNAMICS"}[ename]
        for item, value, _ in items:
            out.append(f"#define MC_{prefix}_{item.upper()} {value}")
    out.append("")
    out.append("/* Log categories (modelDescription.xml LogCategories), in this order. */")
    out.append(f"#define MC_N_LOG_CATEGORIES {len(LOG_CATEGORIES)}")
    out.append(_c_array("char *const", "MC_LOG_CATEGORY_NAMES", [c for c, _ in LOG_CATEGORIES], _c_str, 3))
    out.append("/* Names, in table order. */")
    out.append(_c_array("char *const", "MC_JOINT_NAMES", t.joint_names, _c_str, 3))
    out.append(_c_array("char *const", "MC_FORCE_NAMES", t.force_names, _c_str, 4))
    out.append(_c_array("char *const", "MC_BODY_NAMES", list(t.bodies), _c_str, 6))
    out.append(_c_array("char *const", "MC_MUSCLE_NAMES", t.muscle_names, _c_str, 3))
    out.append("/* Joint topology (joints.csv proximal/distal, as body indices into MC_BODY_NAMES). */")
    out.append(_c_array("int", "MC_JOINT_PROXIMAL", [body_index[b] for b in t.joints["proximal"]]))
    out.append(_c_array("int", "MC_JOINT_DISTAL", [body_index[b] for b in t.joints["distal"]]))
    out.append("/* Default parameter values (start values in modelDescription.xml; sources in its descriptions). */")
    citations = {
        "POSTURE_KP": "paper, Results, Tuning of Control Parameters: 8 (trunk, neck), 10 (upper), 2 (lower) 1/rad",
        "POSTURE_KI": "paper, Tuning of Control Parameters: I and D gains of posture control zero",
        "POSTURE_KD": "paper, Tuning of Control Parameters: I and D gains of posture control zero",
        "FORCE_KP": "paper, Tuning of Control Parameters: 0.002 1/N", "FORCE_KI": "paper: 0.1 1/(N s)",
        "FORCE_KD": "paper: 0 s/N",
        "FORCE_TARGET": "paper, Reaction Force Control: 300 N per hand, 400 N per foot",
        "SIGMOID_S": "paper, posture control: S = 9.19", "SIGMOID_B": "paper, posture control: B = 4.60",
        "BOX_E": "our choice (paper gives no box data): 2 MPa rubber-like pad, forces.csv",
        "BOX_A": "our choice: 50 mm x 50 mm, forces.csv", "BOX_L": "our choice: 20 mm, forces.csv",
        "JOINT_AXIS": "joints.csv; node convention: X anterior, Y superior, Z right in the reference posture", "JOINT_SIGN": "joints.csv",
        "MODE": "total (braced occupant)",
        "DELAY_POSTURE": "0: the paper's controller acts instantly", "DELAY_FORCE": "0: the paper",
        "DELAY_BUFFER_LENGTH": "4096 samples: 409 ms of history at h = 0.1 ms",
        "ACTIVATION_DYNAMICS": "off: the paper",
        "TAU_ACT": "Thelen 2003, J Biomech Eng 125:70-77: 10 ms",
        "TAU_DEACT": "Thelen 2003, J Biomech Eng 125:70-77: 40 ms",
    }
    for b in blocks:
        if b.causality != "parameter" or b.type == "String":
            continue
        if b.key in citations:
            out.append(f"/* {citations[b.key]} */")
        if b.type == "Real":
            if len(b.names) == 1:
                out.append(f"#define MC_DEFAULT_{b.key} {_fmt(b.starts[0])}")
            else:
                out.append(_c_array("double", f"MC_DEFAULT_{b.key}", b.starts, _fmt, 6))
        elif b.type == "Boolean":
            out.append(f"#define MC_DEFAULT_{b.key} {1 if b.starts[0] else 0}")
        elif len(b.names) == 1:
            out.append(f"#define MC_DEFAULT_{b.key} {int(b.starts[0])}")
        else:
            out.append(_c_array("int", f"MC_DEFAULT_{b.key}", [int(s) for s in b.starts], str, 12))
    out.append("")
    out.append("#endif /* MODEL_VARIABLES_H */")
    return "\n".join(out) + "\n"


SOURCE_FILES = ["fmi2.c", "instance.c", "instance_state.c", "controller.c", "kinematics.c", "muscle_table.c",
                "decimal.c"]


def write(path: Path, data: bytes) -> None:
    """Rewrite only on change (no needless recompiles), but always renew the time stamp so the build
    system sees the outputs as newer than the tables and this script."""
    if not path.is_file() or path.read_bytes() != data:
        path.write_bytes(data)
    else:
        path.touch()


def arguments(argv: list[str] | None, doc: str) -> argparse.Namespace:
    """--out DIR and --muscles CSV, for this generator and the FMI 3.0 one."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--muscles", type=Path, default=None, help="muscle table (default modelDescription/muscles.csv)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = arguments(argv, __doc__)
    t = load_tables(args.muscles)
    out: Path = args.out
    (out / "documentation").mkdir(parents=True, exist_ok=True)
    csv_name = Path(args.muscles).name if args.muscles else "muscles.csv"   # a name, not a build path

    write(out / "modelDescription.xml", model_description_xml(t, SOURCE_FILES))
    write(out / "model_variables.h", c_header(t, csv_name).encode())
    # documentation/index.html and the nodes figure it embeds (modelDescription.documentation)
    documentation.write_documentation(out / "documentation", lambda png: documentation.documentation_html(
        t, variable_list(t), ENUMERATIONS, MODEL_VERSION, SOURCE_FILES, png))


if __name__ == "__main__":
    main()
