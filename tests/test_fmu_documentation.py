"""The FMU stands alone: its documentation lets a user wire nodes mode, its model description says who
made it, under which license and with which tool, and what it documents is what the FMU does."""
from __future__ import annotations

import datetime
import re
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from modelDescription.node_figure import non_orthogonal_example, reference_posture
from modelDescription.tables import Tables
from modelDescription.kinematics import nodes_from_frames
from tests.fmu_driver import FmuDriver

FORBIDDEN = re.compile(r"\bissues? [0-9]+|\.\./shared|docs/|/work/|\.md\b")


def _archive_text(fmu_path: Path, name: str) -> str:
    return zipfile.ZipFile(fmu_path).read(name).decode("utf-8")


def test_documentation_points_to_nothing_outside_the_fmu(fmu_path: Path) -> None:
    names = zipfile.ZipFile(fmu_path).namelist()
    for name in ["modelDescription.xml", "documentation/index.html"] + [n for n in names if n.startswith("sources/")]:
        hits = FORBIDDEN.findall(_archive_text(fmu_path, name))
        assert not hits, f"{name} refers to {hits[:3]}, which a downloader of the FMU does not have"


def test_documentation_has_the_joint_table_and_the_wiring_rules(fmu_path: Path, tables: Tables) -> None:
    page = _archive_text(fmu_path, "documentation/index.html")
    for r in tables.joints.itertuples():
        row = (f"<td><code>joint.{r.name}</code></td><td>{r.proximal}</td><td>{r.distal}</td><td>{r.axis}</td>"
               f"<td>{int(r.sign):+d}</td>")
        assert row in page, f"joint table row of {r.name} missing"
    for phrase in ("compression positive", "Node 2</b>: on the part's +X axis", "need <b>not</b> be orthogonal",
                   "-lm", "no direct feedthrough", "Apache", "data:image/png;base64,"):
        assert phrase in page, phrase


def test_nodes_figure_is_packed(fmu_path: Path) -> None:
    png = zipfile.ZipFile(fmu_path).read("documentation/nodes.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_model_description_names_author_license_and_tool(fmu_path: Path) -> None:
    root = ET.fromstring(zipfile.ZipFile(fmu_path).read("modelDescription.xml"))
    assert root.get("license") == "Apache-2.0"
    assert root.get("copyright", "").startswith("Copyright") and root.get("author")
    tool = root.get("generationTool", "")
    assert re.fullmatch(r"muscle-controller \d+\.\d+\.\d+ \(modelDescription\.generate\)", tool), tool
    stamp = datetime.datetime.strptime(root.get("generationDateAndTime", ""), "%Y-%m-%dT%H:%M:%SZ")
    assert stamp.year >= 2026
    assert "A study of muscle control with two feedback controls" in root.get("description", "")


def _reference_nodes(tables: Tables) -> np.ndarray:
    """(17, 3, 3) nodes of the figure's reference posture: node 1 at each origin, nodes 2/3 0.1 m along X/Y."""
    bodies = reference_posture()
    origins = np.array([bodies[b].origin for b in tables.bodies])
    return nodes_from_frames(origins, np.broadcast_to(np.eye(3), (len(tables.bodies), 3, 3)), 0.1)


def _fmu_angles(fmu_path: Path, tables: Tables, nodes: np.ndarray) -> dict[str, float]:
    names = tables.node_input_names()
    with FmuDriver(fmu_path) as d:
        d.set({"input_mode": "nodes"})
        d.initialize(inputs=dict(zip(names, nodes.reshape(-1).tolist())))
        angles = d.get_reals([f"posture.angle.{j}" for j in tables.joint_names])
    return dict(zip(tables.joint_names, angles))


def test_the_documented_reference_posture_gives_zero_angles_in_the_fmu(fmu_path: Path, tables: Tables) -> None:
    angles = _fmu_angles(fmu_path, tables, _reference_nodes(tables))
    assert max(abs(a) for a in angles.values()) < 1e-12


def test_the_documented_non_orthogonal_nodes_work_and_the_wrong_side_flips(fmu_path: Path, tables: Tables) -> None:
    """What the documentation's worked example claims, checked on the FMU itself."""
    ex = non_orthogonal_example()
    forearm = tables.bodies.index("forearm_r")
    nodes = _reference_nodes(tables)
    nodes[forearm] = [ex["node1"], ex["node2"], ex["node3"]]
    assert max(abs(a) for a in _fmu_angles(fmu_path, tables, nodes).values()) < 1e-12
    nodes[forearm, 2] = ex["wrong3"]
    flipped = {j: a for j, a in _fmu_angles(fmu_path, tables, nodes).items() if abs(a) > 1e-9}
    assert flipped and all(j.startswith(("elbow_r.", "wrist_r.")) for j in flipped), flipped
    assert max(abs(a) for a in flipped.values()) == pytest.approx(np.pi, abs=1e-9)


def test_the_documentation_figure_is_drawn_from_the_plants_bodies_and_nodes(tables: Tables) -> None:
    """The reference posture of the figure has the plant's segment geometry and the plant's node spacing: the
    distance between node 1 of two body parts joined by one pivot is the same in any posture; across the two
    pivots of the neck (trunk) it is the straight spine's when the plant's pivots are all at zero."""
    import pybullet as pb

    import plant
    from modelDescription.node_figure import FIGURE_NODE_SPACING
    with plant.Occupant() as occupant:
        seated = occupant.nodes()
        multi = {occupant.joint_pairs[j] for j in occupant.composite_joints}
        for k in range(occupant.n_links):             # the straight posture: every pivot angle zero
            pb.resetJointState(occupant.occ, k, 0.0, 0.0, physicsClientId=occupant.physics_client_id)
        occupant._forget_state()                      # the read-outs re-read the state
        straight = occupant.nodes()
    reference = reference_posture()
    spacing = np.linalg.norm(seated[:, 1:] - seated[:, :1], axis=-1)
    np.testing.assert_allclose(spacing, FIGURE_NODE_SPACING, rtol=1e-9)
    index = {b: i for i, b in enumerate(tables.bodies)}
    assert multi == {("thorax", "head"), ("pelvis", "thorax")}
    for r in tables.joints.drop_duplicates("joint").itertuples():
        nodes = straight if (r.proximal, r.distal) in multi else seated
        d_plant = np.linalg.norm(nodes[index[r.distal], 0] - nodes[index[r.proximal], 0])
        d_reference = np.linalg.norm(reference[r.distal].origin - reference[r.proximal].origin)
        assert d_plant == pytest.approx(d_reference, abs=1e-5), r.joint
