"""modelDescription.kinematics: rotation vectors vs scipy, frames from nodes, joint angles, box forces (paper steps 1-5, Eq. A1/A2)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modelDescription.tables import Tables
from modelDescription.kinematics import (DegenerateNodesError, body_frames, box_resultant_forces, joint_angles_from_nodes,
                                  nodes_from_frames, rotation_matrix, rotation_vector)

# Directions of the anatomical body frames (docs/design.md): X anterior, Y superior, Z right.
ANTERIOR, SUPERIOR, RIGHT = np.eye(3)


def random_unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# ------------------------------------------------------------------ rotation vectors vs scipy

def test_rotation_vector_matches_scipy_on_random_rotations() -> None:
    rotations = Rotation.random(20000, rng=12345)
    ours = rotation_vector(rotations.as_matrix())
    assert np.abs(ours - rotations.as_rotvec()).max() <= 1e-12


@pytest.mark.parametrize("angle", [0.0, 1e-15, 1e-12, 1e-9, 1e-7, 3e-7, 1e-6, 9.99e-5, 1e-4, 1.01e-4, 1e-3,
                                   np.pi / 2 - 1e-9, np.pi / 2, np.pi / 2 + 1e-9, 2.0, 3.0])
def test_rotation_vector_small_and_moderate_angles(angle: float) -> None:
    rng = np.random.default_rng(int(angle * 1e6) + 1)
    rotvecs = angle * random_unit_vectors(rng, 2000)
    matrices = Rotation.from_rotvec(rotvecs).as_matrix()
    ours = rotation_vector(matrices)
    assert np.abs(ours - Rotation.from_matrix(matrices).as_rotvec()).max() <= 1e-12
    assert np.abs(ours - rotvecs).max() <= 1e-12


def test_rotation_vector_within_1e6_of_zero_uniformly() -> None:
    rng = np.random.default_rng(7)
    rotvecs = rng.uniform(0.0, 1e-6, size=(5000, 1)) * random_unit_vectors(rng, 5000)
    matrices = Rotation.from_rotvec(rotvecs).as_matrix()
    assert np.abs(rotation_vector(matrices) - Rotation.from_matrix(matrices).as_rotvec()).max() <= 1e-12


def test_rotation_vector_within_1e6_of_pi() -> None:
    """Near pi the axis is not ambiguous (only exactly at pi): compare the signed vectors."""
    rng = np.random.default_rng(8)
    distances = np.concatenate([rng.uniform(1e-12, 1e-6, 5000), [1e-6, 1e-7, 1e-8, 1e-9, 1e-10]])
    axes = random_unit_vectors(rng, len(distances))
    rotvecs = (np.pi - distances)[:, None] * axes
    matrices = Rotation.from_rotvec(rotvecs).as_matrix()
    ours = rotation_vector(matrices)
    assert np.abs(ours - Rotation.from_matrix(matrices).as_rotvec()).max() <= 1e-12
    assert np.abs(ours - rotvecs).max() <= 1e-12


def test_rotation_vector_at_pi_up_to_sign() -> None:
    """At (numerically) exactly pi, +pi n and -pi n are the same rotation: either is right."""
    rng = np.random.default_rng(9)
    axes = random_unit_vectors(rng, 2000)
    axes[:3] = np.eye(3)                                  # exact half-turns about the frame axes
    matrices = Rotation.from_rotvec(np.pi * axes).as_matrix()
    matrices[:3] = np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])
    ours = rotation_vector(matrices)
    theirs = Rotation.from_matrix(matrices).as_rotvec()
    same = np.abs(ours - theirs).max(axis=1)
    opposite = np.abs(ours + theirs).max(axis=1)
    assert np.minimum(same, opposite).max() <= 1e-12
    assert np.abs(np.linalg.norm(ours, axis=1) - np.pi).max() <= 1e-12
    # Where the matrix is exactly symmetric the sign is a convention; it must still be a rotation vector of it.
    assert np.abs(Rotation.from_rotvec(ours).as_matrix() - matrices).max() <= 1e-12


def test_rotation_vector_vectorised_over_leading_dims() -> None:
    rotations = Rotation.random(24, rng=3)
    matrices = rotations.as_matrix().reshape(2, 3, 4, 3, 3)
    assert rotation_vector(matrices).shape == (2, 3, 4, 3)
    assert np.abs(rotation_vector(matrices).reshape(24, 3) - rotations.as_rotvec()).max() <= 1e-12


def test_rotation_matrix_inverts_rotation_vector() -> None:
    rotations = Rotation.random(1000, rng=4)
    assert np.abs(rotation_matrix(rotations.as_rotvec()) - rotations.as_matrix()).max() <= 1e-14
    assert np.abs(rotation_matrix(np.zeros(3)) - np.eye(3)).max() == 0.0


# ------------------------------------------------------------------ frames from nodes

def test_body_frames_follow_the_paper_step_2() -> None:
    rng = np.random.default_rng(10)
    frames = Rotation.random(17, rng=5).as_matrix()
    origins = rng.normal(size=(17, 3))
    spacing = rng.uniform(0.02, 0.3, size=17)
    nodes = nodes_from_frames(origins, frames, spacing)
    assert np.allclose(nodes[:, 0], origins)
    # Node 3 need not be orthogonal to node 2 (Y comes from Z x X): add a component along X.
    nodes[:, 2] += rng.uniform(-0.5, 0.5, size=(17, 1)) * (nodes[:, 1] - nodes[:, 0])
    recovered = body_frames(nodes)
    assert np.abs(recovered - frames).max() <= 1e-13
    assert np.abs(np.swapaxes(recovered, -1, -2) @ recovered - np.eye(3)).max() <= 1e-14
    assert np.allclose(np.linalg.det(recovered), 1.0)


def test_body_frames_explicit_example() -> None:
    nodes = np.zeros((17, 3, 3))
    nodes[:] = [[1.0, 1.0, 1.0], [3.0, 1.0, 1.0], [2.0, 1.0, 4.0]]   # X1 = (2,0,0), Y1 = (1,0,3)
    frame = body_frames(nodes)[0]
    assert np.allclose(frame[:, 0], [1, 0, 0])
    assert np.allclose(frame[:, 2], [0, -1, 0])          # (2,0,0) x (1,0,3) = (0,-6,0)
    assert np.allclose(frame[:, 1], [0, 0, 1])            # Z x X


# ------------------------------------------------------------------ joint angles

class Skeleton:
    """A pose built body by body from the joints of joints.csv (proximal -> distal tree)."""

    def __init__(self, tables: Tables) -> None:
        self.bodies = list(tables.bodies)
        parents: dict[str, str] = {}
        for prox, dist in zip(tables.joints["proximal"], tables.joints["distal"]):
            parents[dist] = prox
        self.parent = parents
        self.frames = {b: np.eye(3) for b in self.bodies}      # reference posture: all aligned

    def subtree(self, body: str) -> list[str]:
        out = [body]
        for child, parent in self.parent.items():
            if parent == body:
                out += self.subtree(child)
        return out

    def rotate(self, body: str, rotvec_in_body_frame: np.ndarray) -> None:
        """Rotate `body` and everything distal to it about axes fixed in `body`'s current frame."""
        frame = self.frames[body]
        world = frame @ rotation_matrix(rotvec_in_body_frame) @ frame.T
        for b in self.subtree(body):
            self.frames[b] = world @ self.frames[b]

    def nodes(self, rng: np.random.Generator, global_rotation: np.ndarray | None = None) -> np.ndarray:
        frames = np.stack([self.frames[b] for b in self.bodies])
        if global_rotation is not None:
            frames = global_rotation @ frames
        return nodes_from_frames(rng.normal(size=(len(self.bodies), 3)), frames, rng.uniform(0.03, 0.2, 17))


def angle_of(tables: Tables, angles: np.ndarray, name: str) -> float:
    return float(angles[tables.joint_names.index(name)])


def test_reference_posture_gives_zero_angles(tables: Tables) -> None:
    rng = np.random.default_rng(11)
    skeleton = Skeleton(tables)
    for global_rotation in (None, Rotation.random(rng=6).as_matrix()):
        angles = joint_angles_from_nodes(skeleton.nodes(rng, global_rotation), tables)
        assert angles.shape == (36,)
        assert np.abs(angles).max() <= 1e-14


# Each case: (body that moves, its rotation vector in its own frame, joint.csv rotation, expected
# angle, a geometric check of the anatomical direction: (point in the body frame, global direction
# it must move along)). The geometry states the anatomy independently of joints.csv's signs.
POSTERIOR, INFERIOR, LEFT = -ANTERIOR, -SUPERIOR, -RIGHT
ANATOMY_CASES = [
    # knee flexion: the ankle (distal end of the leg, -Y) moves posterior, on both sides
    ("leg_r", -0.5 * RIGHT, "knee_r.flexion_extension", +0.5, (INFERIOR, POSTERIOR)),
    ("leg_l", -0.5 * RIGHT, "knee_l.flexion_extension", +0.5, (INFERIOR, POSTERIOR)),
    # hip adduction: the knee moves medially (left for the right leg, right for the left leg)
    ("thigh_r", +0.3 * ANTERIOR, "hip_r.adduction_abduction", +0.3, (INFERIOR, LEFT)),
    ("thigh_l", -0.3 * ANTERIOR, "hip_l.adduction_abduction", +0.3, (INFERIOR, RIGHT)),
    # hip abduction (negative adduction), mirrored
    ("thigh_r", -0.2 * ANTERIOR, "hip_r.adduction_abduction", -0.2, (INFERIOR, RIGHT)),
    ("thigh_l", +0.2 * ANTERIOR, "hip_l.adduction_abduction", -0.2, (INFERIOR, LEFT)),
    # hip extension: the knee moves posterior
    ("thigh_r", -0.4 * RIGHT, "hip_r.extension_flexion", +0.4, (INFERIOR, POSTERIOR)),
    ("thigh_l", -0.4 * RIGHT, "hip_l.extension_flexion", +0.4, (INFERIOR, POSTERIOR)),
    # hip internal rotation: the front of the thigh turns medially
    ("thigh_r", +0.25 * SUPERIOR, "hip_r.internal_external_rotation", +0.25, (ANTERIOR, LEFT)),
    ("thigh_l", -0.25 * SUPERIOR, "hip_l.internal_external_rotation", +0.25, (ANTERIOR, RIGHT)),
    # ankle plantar flexion: the toes (anterior of the foot) move down
    ("foot_r", -0.35 * RIGHT, "ankle_r.plantarflexion_dorsiflexion", +0.35, (ANTERIOR, INFERIOR)),
    ("foot_l", -0.35 * RIGHT, "ankle_l.plantarflexion_dorsiflexion", +0.35, (ANTERIOR, INFERIOR)),
    # ankle inversion: the sole turns medially, i.e. the lateral edge goes down
    ("foot_r", +0.2 * ANTERIOR, "ankle_r.inversion_eversion", +0.2, (RIGHT, INFERIOR)),
    ("foot_l", -0.2 * ANTERIOR, "ankle_l.inversion_eversion", +0.2, (LEFT, INFERIOR)),
    # neck flexion: the top of the head moves anterior; left lateral flexion: it moves left
    ("head", -0.3 * RIGHT, "neck.flexion_extension", +0.3, (SUPERIOR, ANTERIOR)),
    ("head", -0.3 * ANTERIOR, "neck.lateral_flexion", +0.3, (SUPERIOR, LEFT)),
    # neck left rotation: the face turns left
    ("head", +0.3 * SUPERIOR, "neck.rotation", +0.3, (ANTERIOR, LEFT)),
    # trunk flexion: the thorax top moves anterior
    ("thorax", -0.2 * RIGHT, "trunk.flexion_extension", +0.2, (SUPERIOR, ANTERIOR)),
    # shoulder abduction: the elbow moves laterally
    ("upper_arm_r", -0.6 * ANTERIOR, "shoulder_r.adduction_abduction", -0.6, (INFERIOR, RIGHT)),
    ("upper_arm_l", +0.6 * ANTERIOR, "shoulder_l.adduction_abduction", -0.6, (INFERIOR, LEFT)),
    # shoulder forward flexion (negative backward extension): the elbow moves anterior
    ("upper_arm_r", +0.7 * RIGHT, "shoulder_r.extension_flexion", -0.7, (INFERIOR, ANTERIOR)),
    ("upper_arm_l", +0.7 * RIGHT, "shoulder_l.extension_flexion", -0.7, (INFERIOR, ANTERIOR)),
    # elbow flexion (negative extension): the wrist moves anterior
    ("forearm_r", +0.9 * RIGHT, "elbow_r.extension_flexion", -0.9, (INFERIOR, ANTERIOR)),
    ("forearm_l", +0.9 * RIGHT, "elbow_l.extension_flexion", -0.9, (INFERIOR, ANTERIOR)),
    # wrist ulnar deviation (palms forward: ulna medial): the fingers move medially
    ("hand_r", +0.2 * ANTERIOR, "wrist_r.ulnar_radial_deviation", +0.2, (INFERIOR, LEFT)),
    ("hand_l", -0.2 * ANTERIOR, "wrist_l.ulnar_radial_deviation", +0.2, (INFERIOR, RIGHT)),
    # scapula depression: its lateral end moves down
    ("scapula_r", +0.1 * ANTERIOR, "st_r.depression_elevation", +0.1, (RIGHT, INFERIOR)),
    ("scapula_l", -0.1 * ANTERIOR, "st_l.depression_elevation", +0.1, (LEFT, INFERIOR)),
]


@pytest.mark.parametrize("body, rotvec, rotation, expected, geometry", ANATOMY_CASES,
                         ids=[f"{c[2]}={c[3]:+}" for c in ANATOMY_CASES])
def test_pure_anatomical_motion_gives_its_angle(tables: Tables, body, rotvec, rotation, expected, geometry) -> None:
    point, direction = geometry
    # The geometric statement of the anatomy: the point moves along the named direction.
    moved = rotation_matrix(rotvec) @ point
    assert np.dot(moved - point, direction) > 0.0

    rng = np.random.default_rng(12)
    skeleton = Skeleton(tables)
    skeleton.rotate(body, rotvec)
    for global_rotation in (None, Rotation.random(rng=13).as_matrix()):
        angles = joint_angles_from_nodes(skeleton.nodes(rng, global_rotation), tables)
        assert angle_of(tables, angles, rotation) == pytest.approx(expected, abs=1e-13)
        others = np.delete(angles, tables.joint_names.index(rotation))
        assert np.abs(others).max() <= 1e-13


def test_motion_of_a_proximal_body_leaves_distal_joints_at_zero(tables: Tables) -> None:
    """Rotating the thorax with everything above it changes only the trunk rotations."""
    rng = np.random.default_rng(14)
    skeleton = Skeleton(tables)
    skeleton.rotate("thorax", np.array([0.1, -0.2, 0.3]))
    angles = joint_angles_from_nodes(skeleton.nodes(rng), tables)
    trunk = [tables.joint_names.index(n) for n in
             ("trunk.lateral_flexion", "trunk.rotation", "trunk.flexion_extension")]
    assert np.abs(np.delete(angles, trunk)).max() <= 1e-13
    # trunk rotation vector in the pelvis frame is (0.1, -0.2, 0.3): signs -1, +1, -1 for x, y, z
    assert np.allclose(angles[trunk], [-0.1, -0.2, -0.3], atol=1e-13)


def random_pose_frames(rng: np.random.Generator, tables: Tables, spread: float = 0.6) -> np.ndarray:
    skeleton = Skeleton(tables)
    for body in skeleton.bodies:
        skeleton.rotate(body, rng.normal(scale=spread, size=3))
    return np.stack([skeleton.frames[b] for b in skeleton.bodies])


def test_joint_angles_invariant_to_rigid_motion(tables: Tables) -> None:
    rng = np.random.default_rng(15)
    for _ in range(20):
        frames = random_pose_frames(rng, tables)
        nodes = nodes_from_frames(rng.normal(size=(17, 3)), frames, rng.uniform(0.03, 0.2, 17))
        rotation = Rotation.random(rng=int(rng.integers(1 << 30))).as_matrix()
        translation = rng.normal(scale=5.0, size=3)
        moved = nodes @ rotation.T + translation
        a = joint_angles_from_nodes(nodes, tables)
        b = joint_angles_from_nodes(moved, tables)
        assert np.abs(a - b).max() <= 1e-12


def test_joint_angles_vectorised_over_samples(tables: Tables) -> None:
    rng = np.random.default_rng(16)
    nodes = np.stack([nodes_from_frames(rng.normal(size=(17, 3)), random_pose_frames(rng, tables), 0.1)
                      for _ in range(6)]).reshape(2, 3, 17, 3, 3)
    batch = joint_angles_from_nodes(nodes, tables)
    assert batch.shape == (2, 3, 36)
    one_by_one = np.array([joint_angles_from_nodes(n, tables) for n in nodes.reshape(6, 17, 3, 3)])
    assert np.array_equal(batch.reshape(6, 36), one_by_one)


def test_axis_and_sign_overrides_adapt_to_another_node_convention(tables: Tables) -> None:
    """A tool whose node 2 points superior and node 3 anterior has frames (Y, X, -Z) of ours:
    rotation-vector components (x, y, z) become (y, x, -z); axis/sign overrides recover the angles."""
    rng = np.random.default_rng(17)
    frames = random_pose_frames(rng, tables)
    origins = rng.normal(size=(17, 3))
    ours = nodes_from_frames(origins, frames, 0.1)
    other_frames = np.stack((frames[..., 1], frames[..., 0], -frames[..., 2]), axis=-1)
    theirs = nodes_from_frames(origins, other_frames, 0.1)
    axis = tables.joint_axis_index
    new_axis = np.array([1, 0, 2])[axis]
    new_sign = tables.joint_sign * np.where(axis == 2, -1.0, 1.0)
    expected = joint_angles_from_nodes(ours, tables)
    assert np.abs(joint_angles_from_nodes(theirs, tables) - expected).max() > 0.1   # defaults do not fit
    assert np.abs(joint_angles_from_nodes(theirs, tables, axis=new_axis, sign=new_sign) - expected).max() <= 1e-12
    with pytest.raises(ValueError, match="axis"):
        joint_angles_from_nodes(ours, tables, axis=np.full(36, 3))
    with pytest.raises(ValueError, match="sign"):
        joint_angles_from_nodes(ours, tables, sign=np.zeros(36))


# ------------------------------------------------------------------ degenerate nodes

def good_nodes(tables: Tables) -> np.ndarray:
    return nodes_from_frames(np.zeros((17, 3)), np.broadcast_to(np.eye(3), (17, 3, 3)), 0.1)


def test_coincident_nodes_name_the_body_and_nodes(tables: Tables) -> None:
    nodes = good_nodes(tables)
    b = tables.bodies.index("thigh_l")
    nodes[b, 1] = nodes[b, 0]
    with pytest.raises(DegenerateNodesError, match=r"body part 'thigh_l': nodes 1 and 2 coincide"):
        joint_angles_from_nodes(nodes, tables)
    nodes = good_nodes(tables)
    b = tables.bodies.index("head")
    nodes[b, 2] = nodes[b, 1]
    with pytest.raises(ValueError, match=r"body part 'head': nodes 2 and 3 coincide"):
        body_frames(nodes)


def test_collinear_nodes_name_the_body_and_nodes(tables: Tables) -> None:
    nodes = good_nodes(tables)
    b = tables.bodies.index("forearm_r")
    nodes[b, 2] = nodes[b, 0] + 2.5 * (nodes[b, 1] - nodes[b, 0])
    with pytest.raises(DegenerateNodesError, match=r"body part 'forearm_r': nodes 1, 2 and 3 are collinear"):
        joint_angles_from_nodes(nodes, tables)


def test_non_finite_nodes_name_the_body_and_node(tables: Tables) -> None:
    nodes = good_nodes(tables)
    nodes[tables.bodies.index("foot_r"), 2, 1] = np.nan
    with pytest.raises(DegenerateNodesError, match=r"body part 'foot_r': node 3 .*non-finite"):
        joint_angles_from_nodes(nodes, tables)
    nodes = np.stack([good_nodes(tables)] * 3)
    nodes[2, tables.bodies.index("pelvis"), 0, 0] = np.inf
    with pytest.raises(DegenerateNodesError, match=r"'pelvis': node 1 .*sample \(2,\)"):
        joint_angles_from_nodes(nodes, tables)


def test_bad_node_array_shape_is_an_error() -> None:
    with pytest.raises(ValueError, match="shape"):
        body_frames(np.zeros((17, 3)))


# ------------------------------------------------------------------ box forces (Eq. A1/A2)

def test_box_resultant_forces_hand_computed() -> None:
    E, A, l = 2.0e6, 2.5e-3, 0.02              # axial stiffness E*A/l = 250 kN/m, shear 125 kN/m
    deformations = np.array([[1e-3, 0.0, 0.0],     # F = 250 N
                             [0.0, 2e-3, 0.0],     # Q1 = 250 N
                             [1.2e-3, 0.0, -1.6e-3],  # F = 300, Q2 = -200 -> sqrt(130000)
                             [-1e-3, 0.0, 0.0]])   # tension: resultant is a magnitude
    forces = box_resultant_forces(deformations, E, A, l)
    assert np.allclose(forces, [250.0, 250.0, np.sqrt(300.0**2 + 200.0**2), 250.0], rtol=1e-14)


def test_box_resultant_forces_per_contact_parameters_and_batches() -> None:
    rng = np.random.default_rng(18)
    d = rng.normal(scale=1e-3, size=(5, 4, 3))
    E, A, l = rng.uniform(1e6, 3e6, 4), rng.uniform(1e-3, 4e-3, 4), rng.uniform(0.01, 0.03, 4)
    k = E * A / l
    expected = np.sqrt((k * d[..., 0]) ** 2 + (k / 2 * d[..., 1]) ** 2 + (k / 2 * d[..., 2]) ** 2)
    assert np.allclose(box_resultant_forces(d, E, A, l), expected, rtol=1e-14)
