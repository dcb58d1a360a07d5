"""The spine and neck of the plant (docs/plant.md, "Spine and neck"): two cervical pivots, a thoracic-lumbar
split, the muscle torque of a controlled rotation carried by every pivot that makes it up, the rotation
divided among the pivots by their compliance, PMHS passive ranges in the cadaver, and the 36 controlled
rotations still those of joints.csv, measured between the body parts they name (the FMU's definition)."""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from modelDescription.kinematics import joint_angles_from_nodes
from modelDescription.tables import default_tables
from plant import Occupant, PlantOptions, Pulse
from plant.skeleton import PIVOT_TORQUE_SHARE, pivot_compliance_shares, read_spine_muscles, read_spine_pivots

TABLES = default_tables()
NAMES = TABLES.joint_names
PMHS = read_spine_pivots()
MOTIONS = ("lateral_flexion", "flexion_extension", "rotation")
JOINT_PIVOTS = {"neck": ("neck_lower", "neck_upper"), "trunk": ("trunk_lumbar", "trunk_thoracic")}


def occupant(condition: str = "braced", **kw) -> Occupant:
    return Occupant(Pulse.none(), PlantOptions(condition=condition, settle_time=0.05, release_time=0.0, **kw),
                    t_start=0.0)


@pytest.fixture(scope="module")
def braced():
    occ = occupant()
    yield occ
    occ.close()


def test_neck_and_trunk_are_two_pivots_each_and_the_controlled_rotations_stay_those_of_joints_csv(braced):
    occ = braced
    assert occ.rotation_names == NAMES and len(NAMES) == 36
    assert occ.col_names[:36] == NAMES
    assert sorted(occ.col_names[36:]) == sorted(f"{p}.{m}" for ps in JOINT_PIVOTS.values() for p in ps for m in MOTIONS)
    seg = occ.segments
    # thorax -> neck link -> head, pelvis -> abdomen -> thorax; the 17 body parts keep their names
    assert seg["neck"].parent == "thorax" and seg["head"].parent == "neck"
    assert seg["abdomen"].parent == "pelvis" and seg["thorax"].parent == "abdomen"
    assert occ.extra_segment_names == ["abdomen", "neck"] or set(occ.extra_segment_names) == {"abdomen", "neck"}
    assert occ.nodes().shape == (17, 3, 3)
    # the upper cervical pivot lies above the lower one (mid-gonion vs suprasternale level), the thoracic
    # pivot above the lumbar one (xiphoid vs omphalion)
    assert 0.05 < seg["head"].joint_pos[1] < 0.12
    assert 0.15 < seg["thorax"].joint_pos[1] < 0.3
    assert occ.n_links == 42          # 36 DOFs of the single-pivot joints' chains + 6 for the extra pivots


def test_controlled_angles_of_a_bent_spine_follow_the_fmu_definition_from_the_nodes(braced):
    """Bend every neck and trunk pivot in 3-D (and the arms): the plant's own angles of the 36 rotations (the
    composite of the pivots, as the muscles see them) equal the node-based definition of modelDescription.kinematics."""
    occ = braced
    rng = np.random.default_rng(3)
    q0, _, _ = occ._dof_state()
    try:
        q = q0 + rng.uniform(-0.35, 0.35, q0.shape)
        for k, v in enumerate(q):
            pb.resetJointState(occ.occ, k, float(v), 0.0, physicsClientId=occ._cid)
        occ._forget_state()
        q, qd, _ = occ._dof_state()
        theta_nodes = joint_angles_from_nodes(occ.nodes(), TABLES)
        (theta, _), _ = occ._joint_kinematics(q, qd)
        assert np.abs(theta - theta_nodes).max() < 1e-6      # pybullet link states: ~1e-7
        fast = occ._substep_kinematics(q, qd)[0]
        assert np.abs(fast - theta_nodes).max() < 1e-6
        # the neck's rotation is not the sum of its pivots' when they bend about different axes (a composite)
        ext = occ._extended_kinematics(q, qd)[0]
        j = NAMES.index("neck.flexion_extension")
        lower, upper = occ.col_names.index("neck_lower.flexion_extension"), occ.col_names.index("neck_upper.flexion_extension")
        assert abs(ext[j] - (ext[lower] + ext[upper])) > 1e-4
        # the fast extended map equals the straightforward one, pivots included
        th_r, om_r, G_r = occ._extended_reference(q, qd + rng.standard_normal(q.shape))
        th_f, om_f, G_f = occ._extended_kinematics(q, qd + rng.standard_normal(q.shape) * 0)
        assert np.abs(th_f - th_r).max() < 1e-12
        assert np.abs(G_f - G_r).max() < 1e-12
    finally:
        for k, v in enumerate(q0):
            pb.resetJointState(occ.occ, k, float(v), 0.0, physicsClientId=occ._cid)
        occ._forget_state()


def test_each_pivot_carries_the_whole_torque_of_the_muscles_that_span_it(braced):
    """A torque tau on the column of neck (trunk) flexion, i.e. of muscles that run between the two body parts
    the rotation names, enters the flexion DOF of each of its pivots as share * tau with share 1 (virtual work of
    a torque pair on the two body parts), in the straight initial posture where the flexion axes coincide."""
    occ = braced
    q, qd, _ = occ._dof_state()
    _, _, G = occ._extended_kinematics(q, qd)
    for joint, pivots in JOINT_PIVOTS.items():
        j = NAMES.index(f"{joint}.flexion_extension")
        tau = np.zeros(occ.n_cols)
        tau[j] = 10.0
        Q = G @ tau
        loads = [Q[occ.dof_of_col[occ.col_names.index(f"{p}.flexion_extension")]] for p in pivots]
        ratio = np.array(loads) / (occ.sign[j] * tau[j])
        assert ratio == pytest.approx([PIVOT_TORQUE_SHARE[p] for p in pivots], abs=0.02), (joint, ratio)
        # and nothing of it reaches a DOF of another joint
        other = [k for k in range(occ.n_links) if occ._pivot_dof_joint[k] != occ.joint_of_rot[j]]
        assert np.abs(Q[other]).max() == 0.0


def test_a_muscle_that_crosses_one_pivot_loads_that_pivot_alone(braced):
    """The scalenes end on the cervical vertebrae, the sternocleidomastoid on the skull: activated alone, a
    scalene loads the lower cervical pivot and not the upper one, the sternocleidomastoid both (its flexion
    torque equally). Likewise the lumbar multifidus loads the lumbar pivot only. The shares of a rotation's
    muscle torque among its pivots follow from which muscles cross them (plant/spine_muscles.csv)."""
    occ = braced
    arms = occ.muscle_arms()
    names = list(TABLES.muscle_names)
    single = read_spine_muscles()
    for stem, (pivot, source) in single.items():
        assert source, stem
        for side in ("_R", "_L"):
            i = names.index(stem + side)
            for j, rot in enumerate(NAMES):
                if arms[i, j] != 0.0:
                    assert not rot.startswith(pivot.split("_")[0] + "."), (stem, rot)
    q, qd, _ = occ._dof_state()
    _, _, G = occ._extended_kinematics(q, qd)

    def flexion_loads(muscle, pivots):
        tau = arms[names.index(muscle)] * 100.0                  # 100 N of force
        Q = G @ tau
        return [Q[occ.dof_of_col[occ.col_names.index(f"{p}.flexion_extension")]] for p in pivots]

    lower, upper = flexion_loads("ScalenusAnterior_R", JOINT_PIVOTS["neck"])
    assert abs(lower) > 0.1 and upper == 0.0
    lower, upper = flexion_loads("Sternocleidomastoid_R", JOINT_PIVOTS["neck"])
    assert abs(lower) > 0.1 and upper == pytest.approx(lower, rel=0.02)
    lumbar, thoracic = flexion_loads("MultifidusLumbar_R", JOINT_PIVOTS["trunk"])
    assert abs(lumbar) > 0.1 and thoracic == 0.0
    lumbar, thoracic = flexion_loads("RectusAbdominis_R", JOINT_PIVOTS["trunk"])
    assert abs(lumbar) > 0.1 and thoracic == pytest.approx(lumbar, rel=0.02)
    # the muscles' lengths follow the columns they act on: a single-pivot muscle's length changes with its
    # pivot's angle, not with the composite rotation
    m = occ.muscles
    k = names.index("ScalenusAnterior_R")
    col = occ.col_names.index("neck_lower.flexion_extension")
    assert m.arms[k, col] != 0.0 and m.arms[k, NAMES.index("neck.flexion_extension")] == 0.0


def test_the_rotation_divides_among_the_pivots_by_compliance_and_keeps_the_lumped_stiffness(braced):
    occ = braced
    for joint, pivots in JOINT_PIVOTS.items():
        for m in MOTIONS:
            j = NAMES.index(f"{joint}.{m}")
            cols = [occ.col_names.index(f"{p}.{m}") for p in pivots]
            shares = pivot_compliance_shares(PMHS, list(pivots), m)
            assert shares.sum() == pytest.approx(1.0) and np.all(shares > 0)
            k = occ.k_passive[cols]
            # springs in series: 1 / k_lumped = sum 1 / k_pivot; a static torque bends pivot p by share_p
            k_lumped = 1.0 / (1.0 / k).sum()
            from plant.options import read_joint_properties
            assert k_lumped == pytest.approx(read_joint_properties()[f"{joint}.{m}"]["stiffness_Nm_per_rad"])
            deflection = 1.0 / k
            assert deflection / deflection.sum() == pytest.approx(shares)
            # the passive springs act on the pivots, not on the composite rotation
            assert occ.k_passive[j] == 0.0 and occ.k_stop[j] == 0.0
    # the flexion of the neck: the lower cervical spine takes most of it (C2-T1 91 deg vs C0-C2 46.9 deg)
    s = pivot_compliance_shares(PMHS, ["neck_lower", "neck_upper"], "flexion_extension")
    assert s[0] == pytest.approx(91.0 / (91.0 + 46.9))


def test_cadaver_has_pmhs_ranges_per_pivot_and_volunteers_the_active_range_divided_alike():
    cad, vol = occupant("cadaver"), occupant("relaxed")
    try:
        for name, row in PMHS.items():
            c = cad.col_names.index(name)
            assert math.degrees(cad.rom_min[c]) == pytest.approx(row["rom_min_deg"])
            assert math.degrees(cad.rom_max[c]) == pytest.approx(row["rom_max_deg"])
            assert "assumption" in row["source"] or "PMHS" in row["source"]
        # the PMHS neck (C0-T1) bends further in flexion than the active (AAOS) range of 45 deg
        flex = [cad.col_names.index(f"{p}.flexion_extension") for p in JOINT_PIVOTS["neck"]]
        assert math.degrees(cad.rom_max[flex].sum()) == pytest.approx(15.0 + 45.5)
        from plant.options import read_joint_properties
        props = read_joint_properties()
        for joint, pivots in JOINT_PIVOTS.items():
            for m in MOTIONS:
                cols = [vol.col_names.index(f"{p}.{m}") for p in pivots]
                assert math.degrees(vol.rom_max[cols].sum()) == pytest.approx(props[f"{joint}.{m}"]["rom_max_deg"])
                assert math.degrees(vol.rom_min[cols].sum()) == pytest.approx(props[f"{joint}.{m}"]["rom_min_deg"])
    finally:
        cad.close()
        vol.close()


def test_a_pivot_stops_at_its_pmhs_range_under_a_large_moment():
    """A cadaver's head pushed into flexion by a large moment: each cervical pivot is held near its own PMHS
    flexion limit by its soft stop (a plant that ignored the per-pivot ranges would let one pivot run on)."""
    occ = occupant("cadaver", muscles=False, hold_bias=False, gravity=0.0)
    try:
        j = NAMES.index("neck.flexion_extension")
        for _ in range(round(0.4 / occ._h)):                  # 0.4 s
            q, qd, _ = occ._dof_state()
            Q, _, _ = occ._joint_forces(q, qd, with_bias=False)
            tau = np.zeros(occ.n_cols)
            tau[j] = 15.0                              # N m of flexion on the head against the thorax
            _, _, G = occ._extended_kinematics(q, qd)
            Q = Q + G @ tau
            pb.setJointMotorControlArray(occ.occ, occ.dofs, pb.TORQUE_CONTROL, forces=Q.tolist(),
                                         physicsClientId=occ._cid)
            pb.stepSimulation(physicsClientId=occ._cid)
        q, qd, _ = occ._dof_state()
        ext = occ._extended_kinematics(q, qd)[0]
        for p in JOINT_PIVOTS["neck"]:
            c = occ.col_names.index(f"{p}.flexion_extension")
            limit = occ.rom_max[c]
            assert ext[c] > 0.6 * limit, p                      # bent towards its limit
            assert ext[c] < limit + math.radians(8.0), p        # and held there by its stop
    finally:
        occ.close()


def test_the_spine_assumptions_are_options_for_the_sensitivity_study():
    """The thoracic pivot's assumed range and the neck link's mass are plant options (cosim.studies.bench.sensitivity varies
    them by +-50 %): the range scales, the neck link's mass comes out of the head's (total mass unchanged)."""
    base, varied = occupant(), occupant(thoracic_range_scale=1.5, neck_link_mass=1.5)
    try:
        c = base.col_names.index("trunk_thoracic.flexion_extension")
        cad_ratio = varied.rom_max[c] / base.rom_max[c]
        # volunteers: the lumped active range is divided in the PMHS proportion, which the scale shifts
        assert cad_ratio > 1.0
        assert varied.segments["neck"].mass == 1.5
        total = lambda o: sum(s.mass for s in o.segments.values())  # noqa: E731
        assert total(varied) == pytest.approx(total(base))
        from plant import PlantOptions as PO
        with pytest.raises(ValueError, match="neck_link_mass"):
            PO(neck_link_mass=0.0)
    finally:
        base.close()
        varied.close()
