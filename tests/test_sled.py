"""The sled rig: grips, soft contacts, belt, passive cadaver, windowed peaks and validate's checks.

Run: .venv/bin/python -m pytest tests/test_sled.py -q
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cosim.core.lockstep import PEAK_EDGE, PEAK_WINDOW, windowed_peak
from cosim.studies.validate import (ENERGY_RISE_LIMIT, SURFACE_LIMIT_N, energy_rise, literature_comparisons, physics_checks,
                            qualitative_checks)
from modelDescription.body import SOLE_Y
from plant import Occupant, PlantOptions, Pulse
from plant.contacts import Grips, SoftContacts, Surface, tissue_compression, tissue_energy, tissue_force
from plant.environment import BACK_TISSUE_STIFFNESS, GRIP_LIMITS, PAN_LOAD_FRACTION, SEAT_TISSUE_STIFFNESS

H = 0.001


def _sled_5g(t_start: float, **options) -> Occupant:
    """The occupant on the paper's 5 G half-sine (pulse at t = 0), plant options by keyword."""
    return Occupant(Pulse.half_sine(5.0, 9.7, t_start=0.0), PlantOptions(**options), t_start=t_start)


def _run(occ: Occupant, t_end: float, activation=None):
    zeros = np.zeros(occ.n_muscles)
    out = []
    while occ.time < t_end - 1e-9:
        occ.step(zeros if activation is None else activation, H)
        out.append((occ.time, occ.surface_forces(), occ.grip_forces(), occ.belt_forces()["shoulder"]))
    return out


# ------------------------------------------------------------------------------------------ contact elements
def _plane(extent=1.0) -> Surface:
    return Surface("floor", np.eye(3), np.array([[-extent, extent], [-extent, extent]]))


def test_soft_contact_never_pulls_and_friction_is_bounded():
    c = SoftContacts([_plane()], [0], 0.05, 1e4, 2.0, 100.0, 1e4, 100.0, 0.5)
    origin, still = np.zeros((1, 3)), np.zeros((1, 3))
    f, _ = c.forces(np.array([[0.0, 0.0, 0.06]]), still, origin, still)          # above the surface
    assert np.all(f == 0.0)
    f, point = c.forces(np.array([[0.0, 0.0, 0.04]]), np.array([[0.0, 0.0, 5.0]]), origin, still)  # leaving fast
    assert f[0, 2] == 0.0                                                        # damping never makes it pull
    rng = np.random.default_rng(1)
    for _ in range(200):
        centre = np.array([[rng.normal(0, 0.05), rng.normal(0, 0.05), 0.05 - abs(rng.normal(0, 0.01))]])
        f, point = c.forces(centre, rng.normal(0, 1.0, (1, 3)), origin, still)
        assert f[0, 2] >= 0.0
        assert np.hypot(f[0, 0], f[0, 1]) <= 0.5 * f[0, 2] + 1e-9
        assert point[0, 2] == pytest.approx(centre[0, 2] - 0.05)


def test_soft_contact_sticks_then_slips():
    c = SoftContacts([_plane()], [0], 0.05, 1e4, 0.0, 0.0, 1e4, 0.0, 0.5)
    origin, still = np.zeros((1, 3)), np.zeros((1, 3))
    pressed = 0.04                                        # 10 mm compression: 100 N normal, 50 N friction limit
    c.forces(np.array([[0.0, 0.0, pressed]]), still, origin, still)
    f, _ = c.forces(np.array([[0.002, 0.0, pressed]]), still, origin, still)      # 2 mm: 20 N, sticks
    assert f[0, 0] == pytest.approx(-20.0)
    f, _ = c.forces(np.array([[0.02, 0.0, pressed]]), still, origin, still)       # 20 mm: capped at 50 N, slides
    assert f[0, 0] == pytest.approx(-50.0)
    f, _ = c.forces(np.array([[0.019, 0.0, pressed]]), still, origin, still)      # the anchor moved with it
    assert abs(f[0, 0]) < 50.0 and f[0, 0] > -50.0 + 5.0


def test_tissue_law_stiffens_with_its_load_and_its_energy_and_inverse_agree():
    """Fung's law: stiffness k0 + F / d0 (so the force at twice the compression is more than twice as large),
    energy its integral, compression its inverse; d0 = 0 is the linear spring."""
    k0, d0 = 16e3, 0.012
    d = np.linspace(0.0, 0.04, 4001)
    f = tissue_force(k0, d0, d)
    stiffness = np.gradient(f, d)
    assert np.allclose(stiffness[1:-1], k0 + f[1:-1] / d0, rtol=1e-3)
    assert tissue_force(k0, d0, 0.02) > 2.0 * tissue_force(k0, d0, 0.01)
    energy = tissue_energy(k0, d0, d)
    trapezoid = np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(d))))
    assert np.allclose(energy, trapezoid, rtol=1e-5, atol=1e-6)
    for force in (10.0, 600.0, 3000.0):
        assert tissue_force(k0, d0, tissue_compression(k0, d0, force)) == pytest.approx(force)
    assert tissue_force(k0, 0.0, 0.01) == pytest.approx(160.0)
    assert tissue_energy(k0, 0.0, 0.01) == pytest.approx(0.8)
    assert tissue_compression(k0, 0.0, 160.0) == pytest.approx(0.01)


def test_seat_pan_tissue_has_the_measured_stiffness_at_the_seated_load():
    """The pan's law (all its spheres together) is tangent to SEAT_TISSUE_STIFFNESS at the seated load and softer
    below it; the back and the feet stay linear; with the ratio 1 the pan is linear too."""
    with _sled_5g(-0.05, condition="relaxed") as occ, _sled_5g(-0.05, tissue_unloaded_stiffness_ratio=1.0) as lin:
        c = occ.contacts
        pan = c.surface_of == 0
        k0, d0 = c.k_n[pan].sum(), c.d0[pan][0]
        assert np.all(c.d0[pan] == d0) and d0 > 0.0 and np.all(c.d0[~pan] == 0.0)
        weight = sum(s.mass for s in occ.segments.values()) * 9.80665
        load = PAN_LOAD_FRACTION * weight
        assert k0 + load / d0 == pytest.approx(SEAT_TISSUE_STIFFNESS)
        assert k0 < 0.5 * SEAT_TISSUE_STIFFNESS
        assert np.all(lin.contacts.d0 == 0.0) and lin.contacts.k_n[pan].sum() == pytest.approx(SEAT_TISSUE_STIFFNESS)


def test_back_stiffness_scale_changes_the_back_alone():
    """`back_stiffness_scale` (the sensitivity table's seat-back row) scales the back's springs, its damping by
    the square root (same damping ratio), and leaves every other contact as it is."""
    with _sled_5g(-0.05, condition="relaxed") as base, _sled_5g(-0.05, condition="relaxed",
                                                                 back_stiffness_scale=2.0) as stiff:
        a, b = base.contacts, stiff.contacts
        back = a.surface_of == 1
        assert back.sum() == 3 and a.k_n[back].sum() == pytest.approx(BACK_TISSUE_STIFFNESS)
        assert b.k_n[back] == pytest.approx(2.0 * a.k_n[back])
        assert b.c_n[back] == pytest.approx(np.sqrt(2.0) * a.c_n[back])
        assert np.array_equal(b.k_n[~back], a.k_n[~back]) and np.array_equal(b.c_n[~back], a.c_n[~back])


def test_seat_angles_turn_the_seat_and_recline_the_occupant_with_its_back():
    """`seat_back_recline_deg` and `seat_pan_angle_deg` (sensitivity rows) turn the back and the pan; the pelvis and
    thorax recline with the back, so the shanks and the soles turn with them and the ankles meet the same plates
    at another angle, one degree for one."""
    from plant import initial_posture
    ankle = "ankle_r.plantarflexion_dorsiflexion"
    assert initial_posture(PlantOptions(seat_back_recline_deg=5.0))[ankle] == pytest.approx(
        initial_posture(PlantOptions())[ankle] - 5.0, abs=1e-6)
    with _sled_5g(-0.05, condition="relaxed") as base, _sled_5g(-0.05, condition="relaxed", seat_back_recline_deg=5.0,
                                                                 seat_pan_angle_deg=15.0) as turned:
        for occ, back, pan in ((base, 10.0, 10.0), (turned, 5.0, 15.0)):
            n_pan, n_back = (surface.frame[:, 2] for surface in occ._seat_surfaces)
            assert math.degrees(math.atan2(-n_pan[0], n_pan[2])) == pytest.approx(pan)
            assert math.degrees(math.atan2(n_back[2], n_back[0])) == pytest.approx(back)
        # the occupant sits upright with the upright back: its head further forward of the seat line
        assert turned.head_cg()[0] > base.head_cg()[0] + 0.02


def test_grip_caps_the_resultant_and_lets_the_hand_slide():
    g = Grips(np.eye(3)[None], np.array([100.0]), 1e4, 0.0)
    plate, still = np.zeros((1, 3)), np.zeros((1, 3))
    g.attach(np.zeros((1, 3)), plate)
    f = g.forces(np.array([[0.003, 0.0, 0.004]]), still, plate, still)           # 5 mm pull: 50 N, held
    assert np.linalg.norm(f) == pytest.approx(50.0)
    f = g.forces(np.array([[0.03, 0.0, 0.04]]), still, plate, still)             # 50 mm pull: capped at 100 N
    assert np.linalg.norm(f) == pytest.approx(100.0)
    f = g.forces(np.array([[0.03, 0.0, 0.04]]), still, plate, still)
    assert np.linalg.norm(f) == pytest.approx(100.0)                              # the anchor slid: not more
    f = g.forces(np.array([[0.0, 0.0, -0.01]]), still, plate, still)             # pushing is the palm's, not the grip's
    assert f[0, 2] <= 0.0 + 1e-12
    none = Grips(np.eye(3)[None], np.array([0.0]), 1e4, 0.0)
    none.attach(np.zeros((1, 3)), plate)
    assert np.all(none.forces(np.array([[0.0, 0.0, 0.05]]), still, plate, still) == 0.0)


# ------------------------------------------------------------------------------------------ the plant
@pytest.fixture(scope="module")
def cadaver_5g():
    with _sled_5g(-0.05, condition="cadaver") as occ:
        bias = occ._bias.copy()
        yield occ, bias, _run(occ, 0.3)


def test_cadaver_has_no_grip_and_no_hold_bias(cadaver_5g):
    occ, bias, rows = cadaver_5g
    assert GRIP_LIMITS["cadaver"] == 0.0 and not occ.options.hold_bias
    assert np.all(bias == 0.0)                                # passive: no hold torque after settling
    assert all(np.all(g == 0.0) for _, _, g, _ in rows)      # contact and friction only, never a grip force


def test_cadaver_hands_release_from_the_wheel(cadaver_5g):
    """With no grip, nothing holds a cadaver's hand on the rim when the body is thrown forward and up off it."""
    occ, _, rows = cadaver_5g
    hands = np.array([[s["hand_r"], s["hand_l"]] for _, s, _, _ in rows])
    assert np.all(hands >= 0.0)
    # every sample: the hand force on the wheel is the palm contact only (pushing); the grip carries none
    assert np.all(occ.grip_forces() == 0.0)


def test_no_contact_surface_above_the_bound(cadaver_5g):
    _, _, rows = cadaver_5g
    peak = max(max(s.values()) for _, s, _, _ in rows)
    assert 0.0 < peak < SURFACE_LIMIT_N


def test_contact_peaks_converge_when_the_substep_is_halved():
    """Peak surface forces of a passive 5 G run (no controller) change by at most 2 % of the largest at half the
    default substep."""
    peaks = []
    for substep in (PlantOptions().substep, PlantOptions().substep / 2):
        with _sled_5g(-0.02, condition="cadaver", substep=substep) as occ:
            rows = _run(occ, 0.2)
            peaks.append({k: max(s[k] for _, s, _, _ in rows) for k in rows[0][1]})
    # every surface, hands included; each carries tens of newtons at least
    assert set(peaks[0]) == {"pan", "back", "hand_r", "hand_l", "foot_r", "foot_l"}
    largest = max(peaks[0].values())
    for name in peaks[0]:
        a, b = peaks[0][name], peaks[1][name]
        assert max(a, b) > 20.0, (name, a, b)
        assert abs(a - b) <= 0.02 * max(max(a, b), largest), (name, a, b)


def test_every_reported_figure_of_the_validation_runs_converges(fmu_path):
    """All eight validate runs of the paper set, FMU in the loop: every figure summary.json, validate and its
    report give (regional peaks and their times, head rotation, seat, belt, wheel and plate forces) changes by at
    most 2 %, or its floor (1 mm, 1 deg, 2 ms, 2 % of the run's largest force), when the communication step and
    the substep are both halved (cosim.studies.bench.convergence)."""
    from cosim.studies.bench.convergence import convergence_table, summary_line
    table = convergence_table("paper", workers=2, fmu_path=fmu_path)
    assert set(table["run"]) == {f"{c}_{p}" for c in ("cadaver", "relaxed", "braced", "braced_emg")
                                 for p in ("2.5g", "5g")}
    assert len(table) > 300
    failed = table[~table["converged"]]
    assert failed.empty, (summary_line(table), failed[["run", "figure", "default steps", "half steps"]].to_dict("records"))


def test_belt_slack_delays_the_belt_load():
    """The retractor pays out its lock-up slack before the webbing carries load: more slack, later load."""
    onset = []
    for slack in (0.0, 0.05):
        with _sled_5g(-0.01, condition="cadaver", belt_slack=slack) as occ:
            rows = _run(occ, 0.15)
            # unlocked: the retractor's comfort tension (to the residual settling motion of the cadaver's
            # head and trunk, < 0.1 mm per substep: the unlocked retractor follows it one substep late)
            assert rows[0][3] == pytest.approx(5.0, abs=0.5)
            onset.append(next(t for t, _, _, belt in rows if belt > 100.0))
    assert onset[1] > onset[0] + 0.01


@pytest.mark.parametrize("condition", ["relaxed", "braced"])
def test_relaxed_and_braced_volunteers_grip_within_their_limits(condition):
    """The grip carries load in both conditions and never more than its limit: the relaxed hand (25 N) reaches
    its limit and slides; the braced one (250 N) holds below it (here without activations, about 60 N)."""
    with _sled_5g(-0.01, condition=condition) as occ:
        peak = max(g.max() for _, _, g, _ in _run(occ, 0.15))
    assert 0.0 < peak <= GRIP_LIMITS[condition] + 1e-9
    if condition == "relaxed":
        assert peak > 0.5 * GRIP_LIMITS["relaxed"]                 # the weak grip is loaded to its limit


def _heel_lift(ts: pd.DataFrame, foot: str) -> np.ndarray:
    """The heel's contact point (0.02 m behind the ankle, on the sole) lifted off its plate (m, + = off), per
    row, from the foot's nodes: at t_start the sole lies on the plate (the ankles are set so), so the plate is
    the plane through the heel then, normal to the foot's superior axis then."""
    o, x, y = (ts[[f"node.{foot}.{k}.{c}" for c in "xyz"]].to_numpy() for k in (1, 2, 3))
    ex, ey = (x - o) / 0.1, (y - o) / 0.1                   # nodes 2, 3 = origin + 0.1 m along X, Y
    heel = o - 0.02 * ex + SOLE_Y * ey
    return (heel - heel[0]) @ ey[0]


@pytest.fixture(scope="module")
def braced_bracing(fmu_path):
    """The braced 5 G run's 0.2 s of bracing before the pulse (FMU in the loop, nodes recorded)."""
    from cosim.core.lockstep import run
    from cosim.core.scenario import paper_scenario
    return run(paper_scenario("braced", "5g", write_outputs=False, fmu_path=fmu_path, t_end=0.0, record_nodes=True))


def test_braced_heels_stay_on_their_plates_while_bracing(braced_bracing):
    """The force control's pedal push keeps each braced foot flat on its plate through the 0.2 s of bracing
    before the pulse: the ankle moment of the triceps surae's share of the push stays below what the plate
    force carries through the ball of the foot (docs/plant.md "Contacts"). With the calf at the vasti's share
    (P 0.3 / 0.2 / 0.3) the heels rose ~21 mm and the foot stood on its ball."""
    r = braced_bracing
    for foot in ("foot_r", "foot_l"):
        lift = _heel_lift(r.timeseries, foot)
        assert lift.max() < 0.002, (foot, lift.max())        # within the heel pad's compression (~1 mm)
    assert r.summary["force_at_t0_N"]["foot_r"] == pytest.approx(400.0, rel=0.15)   # while pushing at its target


def test_braced_feet_press_their_plates_without_substep_oscillation(braced_bracing):
    """The pressed foot and its plate, coupled through the heel and ball tissue, stay steady at the 1 ms substep:
    consecutive samples of the plate force differ by a fraction of a percent over the last 50 ms of bracing.
    With the heel pad's damping at 300 N s/m the force alternated between about 350 and 503 N every substep
    (a period-2 oscillation of the explicit contact), while a 0.5 ms substep gave a steady 402 N."""
    ts = braced_bracing.timeseries
    late = ts[ts["time"] >= -0.05]
    for foot in ("foot_r", "foot_l"):
        force = late[f"surface.{foot}"].to_numpy()
        assert force.mean() > 300.0, (foot, force.mean())
        step_change = np.abs(np.diff(force)).mean()
        assert step_change < 0.005 * force.mean(), (foot, step_change, force.mean())


# ------------------------------------------------------------------------------------------ windowed peaks
def test_windowed_peak_finds_the_maximum_and_its_time():
    t = np.arange(-0.1, 0.4, 0.001)
    v = np.exp(-((t - 0.12) / 0.03) ** 2)
    value, at = windowed_peak(t, v, 0.0)
    assert value == pytest.approx(1.0, abs=1e-3) and at == pytest.approx(0.12, abs=1e-9)


def test_a_maximum_in_the_last_10_ms_is_not_a_peak():
    t = np.arange(-0.1, 0.4, 0.001)
    rising = np.clip(t, 0, None)                           # still rising at the window's end
    assert windowed_peak(t, rising, 0.0) == (None, None)
    late = np.exp(-((t - (PEAK_WINDOW - 0.5 * PEAK_EDGE)) / 0.02) ** 2)
    assert windowed_peak(t, late, 0.0) == (None, None)
    inside = np.exp(-((t - (PEAK_WINDOW - 2 * PEAK_EDGE)) / 0.02) ** 2)
    assert windowed_peak(t, inside, 0.0)[0] is not None
    # and a later, larger maximum outside the window does not count
    t2 = np.arange(0.0, 0.5, 0.001)
    v2 = np.exp(-((t2 - 0.1) / 0.02) ** 2) + 2 * np.exp(-((t2 - 0.4) / 0.02) ** 2)
    assert windowed_peak(t2, v2, 0.0)[1] == pytest.approx(0.1)


# ------------------------------------------------------------------------------------------ validate's checks
@dataclass
class _FakeScenario:
    pulse_start: float = 0.0


@dataclass
class _FakeResult:
    summary: dict[str, Any]
    timeseries: pd.DataFrame = field(default_factory=pd.DataFrame)
    scenario: _FakeScenario = field(default_factory=_FakeScenario)


def _summary(fwd: float, down: float, regions: float = 1.0, surface: float = 1000.0, down_found: bool = True):
    peaks = {f"{r}.forward": {"value_m": fwd * regions, "time_s": 0.1}
             for r in ("head_cg", "t1", "shoulder_r", "shoulder_l", "h_point", "knee_r", "knee_l")}
    peaks["head_cg.forward"] = {"value_m": fwd, "time_s": 0.1}
    peaks["head_cg.downward"] = {"value_m": down if down_found else None, "time_s": 0.12 if down_found else None}
    return {"complete": True, "peaks": peaks, "surface_force_max_N": {"pan": surface, "back": 100.0},
            "force_at_t0_N": {"foot_r": 400.0, "foot_l": 400.0, "hand_r": 100.0, "hand_l": 100.0},
            "pulse": {"start_s": 0.0}, "pulse_end_s": 0.1, "peak_window_s": [0.0, PEAK_WINDOW]}


def _matrix(**by_condition):
    out = {}
    for pulse, scale in (("2.5g", 0.5), ("5g", 1.0)):
        for c, (f, d) in by_condition.items():
            out[(c, pulse)] = _FakeResult(_summary(f * scale, d * scale))
    return out


def test_findings_pass_on_the_papers_ordering():
    res = _matrix(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03))
    res[("braced", "5g")].summary["peaks"].update(
        {f"{r}.forward": {"value_m": 0.1 * 0.9, "time_s": 0.1} for r in ("t1", "shoulder_r", "shoulder_l", "h_point",
                                                                           "knee_r", "knee_l")})
    res[("braced", "2.5g")].summary["peaks"].update(
        {f"{r}.forward": {"value_m": 0.05 * 0.7, "time_s": 0.1} for r in ("t1", "shoulder_r", "shoulder_l", "h_point",
                                                                            "knee_r", "knee_l")})
    res[("braced", "5g")].summary["peaks"]["head_cg.forward"]["value_m"] = 0.09
    res[("braced", "2.5g")].summary["peaks"]["head_cg.forward"]["value_m"] = 0.035
    failed = [c.line() for c in qualitative_checks(res) if c.enforced and not c.passed]
    assert not failed, failed


@pytest.mark.parametrize("broken, name", [
    (dict(cadaver=(0.09, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03)), "cadaver > relaxed and braced"),
    (dict(cadaver=(0.15, 0.01), relaxed=(0.10, 0.02), braced=(0.08, 0.03)), "downward head excursion cadaver > relaxed"),
    (dict(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.12, 0.03)), "forward head excursion braced < relaxed"),
    (dict(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.01)), "downward head excursion braced > relaxed"),
    (dict(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03)), "every region"),
])
def test_each_finding_fails_on_a_plant_that_violates_it(broken, name):
    res = _matrix(**broken)
    if name == "every region":                       # braced knees move further than relaxed
        res[("braced", "5g")].summary["peaks"]["knee_r.forward"]["value_m"] = 0.2
    checks = [c for c in qualitative_checks(res) if name in c.name]
    assert checks and any(not c.passed for c in checks), [c.line() for c in checks]
    assert all("mm" in c.detail or "%" in c.detail or "not found" in c.detail for c in checks)


def test_pedal_force_check_fails_off_target():
    res = _matrix(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03))
    res[("braced", "5g")].summary["force_at_t0_N"]["foot_r"] = 300.0
    bad = [c for c in qualitative_checks(res) if "foot_r force" in c.name and not c.passed]
    assert len(bad) == 1 and "300 N" in bad[0].detail


def _comparisons_by_kind(res):
    """literature_comparisons keyed '<pulse> similar' (relaxed vs cadaver) and '<pulse> upper' (cadaver vs braced)."""
    return {c.name.split(":")[0] + (" similar" if "similar" in c.name else " upper"): c
            for c in literature_comparisons(res)}


def test_beeman_comparisons_are_reported_and_follow_the_numbers():
    """Beeman et al. 2012: relaxed volunteers and PMHS fairly similar region by region (except the head, and at
    5 G the right knee and C7), the PMHS upper body ahead of the braced volunteers'. Reported, never enforced."""
    res = _matrix(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03))
    for pulse in ("2.5g", "5g"):                       # relaxed regions as far as the cadaver's, head aside
        res[("relaxed", pulse)].summary["peaks"].update(
            {k: dict(v) for k, v in res[("cadaver", pulse)].summary["peaks"].items() if k != "head_cg.forward"
             and k.endswith(".forward")})
    checks = literature_comparisons(res)
    assert len(checks) == 4 and all(not c.enforced and c.status == "INFO" for c in checks)
    assert all(c.passed for c in checks), [c.line() for c in checks]
    # a relaxed shoulder half the cadaver's is outside "fairly similar"; at 5 G the right knee is exempt
    res[("relaxed", "2.5g")].summary["peaks"]["shoulder_l.forward"]["value_m"] *= 0.5
    res[("relaxed", "5g")].summary["peaks"]["knee_r.forward"]["value_m"] *= 0.5
    by = _comparisons_by_kind(res)
    assert not by["2.5g similar"].passed
    assert "0.50x" in by["2.5g similar"].detail and "outside 1" in by["2.5g similar"].detail
    assert by["5g similar"].passed and "knee_r" not in by["5g similar"].detail
    # a cadaver T1 still rising at the window's end is a lower bound: ahead of braced all the same, and a relaxed
    # T1 below half of that bound is outside the band, not open
    t = np.arange(0.0, PEAK_WINDOW + 0.0005, 0.001)
    res[("cadaver", "2.5g")].timeseries = pd.DataFrame({"time": t, "region.t1.forward_excursion": 0.4 * t})
    res[("cadaver", "2.5g")].summary["peaks"]["t1.forward"] = {"value_m": None, "time_s": None}
    res[("relaxed", "2.5g")].summary["peaks"]["shoulder_l.forward"]["value_m"] *= 2.0
    res[("relaxed", "2.5g")].summary["peaks"]["t1.forward"]["value_m"] = 0.04
    by = _comparisons_by_kind(res)
    assert by["2.5g upper"].passed and ">= 100.0" in by["2.5g upper"].detail, by["2.5g upper"].line()
    assert not by["2.5g similar"].passed and "(<= 0.40x)" in by["2.5g similar"].detail, by["2.5g similar"].line()
    res[("relaxed", "2.5g")].summary["peaks"]["t1.forward"]["value_m"] = 0.09      # 0.9x of a lower bound: open
    by = _comparisons_by_kind(res)
    assert not by["2.5g similar"].passed and "open 1" in by["2.5g similar"].detail


def test_physics_checks_fail_on_a_spike_a_missing_peak_and_an_energy_gain():
    t = np.arange(-0.2, 0.4005, 0.001)
    energy = 100.0 + np.where(t < 0.0, 0.0, 50.0) - 10.0 * np.clip(t - 0.1, 0, None)   # dissipating after 0.1 s
    good = _FakeResult(_summary(0.15, 0.06), pd.DataFrame({"time": t, "energy": energy}))
    res = {("cadaver", "5g"): good}
    assert all(c.passed for c in physics_checks(res)), [c.line() for c in physics_checks(res)]
    gaining = energy + np.where(t > 0.2, 5.0 * (t - 0.2), 0.0) * 20                     # +20 J after 0.2 s
    spiky = _FakeResult(_summary(0.15, 0.06, surface=SURFACE_LIMIT_N + 500.0, down_found=False),
                        pd.DataFrame({"time": t, "energy": gaining}))
    checks = physics_checks({("cadaver", "5g"): spiky})
    failed = {c.name.split(": ", 1)[1] for c in checks if not c.passed}
    assert any("3 kN" in n for n in failed) and any("peaks found" in n for n in failed) \
        and any("energy" in n for n in failed), failed
    rise = energy_rise(pd.DataFrame({"time": t, "energy": gaining}), 0.1)
    assert rise > ENERGY_RISE_LIMIT


def _all_checks(res):
    return qualitative_checks(res) + physics_checks(res)


@pytest.mark.parametrize("broken", [
    dict(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03)),
    dict(cadaver=(0.09, 0.01), relaxed=(0.10, 0.02), braced=(0.12, 0.01)),
])
def test_every_margin_lies_on_the_side_of_its_verdict(broken):
    res = _matrix(**broken)
    res[("braced", "5g")].summary["force_at_t0_N"]["foot_r"] = 300.0       # 40 N outside the 15 % band
    res[("cadaver", "5g")].summary["surface_force_max_N"]["pan"] = SURFACE_LIMIT_N + 500.0
    checks = [c for c in _all_checks(res) if c.enforced]
    assert any(c.passed for c in checks) and any(not c.passed for c in checks)
    for c in checks:
        assert c.margin is not None and c.unit, c.line()
        assert (c.margin > 0) == c.passed or (c.margin == 0 and c.passed), c.line()
        assert c.unit in c.margin_text() and c.margin_text() in c.line()
    by_name = {c.name: c for c in checks}
    assert by_name["5g: braced foot_r force at t = 0 within 15% of 400 N"].margin == pytest.approx(-40.0)
    assert by_name["cadaver_5g: no contact surface above 3 kN"].margin == pytest.approx(-500.0)
    # the later head peak (downward, 0.12 s) lies 120 ms before the window's last 10 ms
    assert by_name["cadaver_5g: head peaks found inside the window"].margin == pytest.approx(
        1000 * (PEAK_WINDOW - PEAK_EDGE - 0.12))
    fwd = by_name["5g: forward head excursion braced < relaxed"]
    assert fwd.margin == pytest.approx(1000 * (broken["relaxed"][0] - broken["braced"][0]))


def test_peak_time_margin_counts_from_the_end_of_a_run_that_stops_inside_the_window():
    short = _FakeResult(_summary(0.15, 0.06), pd.DataFrame({"time": np.arange(-0.2, 0.2005, 0.001)}))
    found = [c for c in physics_checks({("cadaver", "5g"): short}) if "peaks found" in c.name]
    assert len(found) == 1 and found[0].margin == pytest.approx(1000 * (0.2 - PEAK_EDGE - 0.12))


def test_a_margin_that_needs_a_missing_peak_is_not_a_number():
    res = _matrix(cadaver=(0.15, 0.06), relaxed=(0.10, 0.02), braced=(0.08, 0.03))
    res[("relaxed", "2.5g")] = _FakeResult(_summary(0.05, 0.01, down_found=False))
    checks = [c for c in _all_checks(res) if c.name.startswith(("2.5g: downward", "relaxed_2.5g: head peaks"))]
    assert len(checks) == 3 and all(not c.passed and c.margin is None for c in checks), [c.line() for c in checks]
    assert all("margin n/a" in c.line() for c in checks)


# ------------------------------------------------------------------------------------------ the EMG condition
def test_emg_condition_runs_open_loop_without_a_controller(tmp_path):
    """The paper's fourth condition: constant activations from the CSV drive the plant; no FMU is loaded."""
    from cosim.core.lockstep import run
    from cosim.core.scenario import DEFAULT_EMG_CSV, paper_scenario
    s = paper_scenario("braced_emg", "2.5g", write_outputs=False, fmu_path=tmp_path / "no_such.fmu", t_end=0.05)
    r = run(s)
    assert r.complete and r.summary["mode"] == "open loop"
    levels = pd.read_csv(DEFAULT_EMG_CSV).set_index("muscle")["activation"]
    acts = r.timeseries[[c for c in r.timeseries.columns if c.startswith("activation.")]]
    first = acts.iloc[0]
    assert np.allclose(acts.iloc[:-1].to_numpy(), first.to_numpy()[None, :])       # constant in time
    assert np.allclose(first.to_numpy(), levels[[c.removeprefix("activation.") for c in acts.columns]].to_numpy())


def test_emg_levels_push_less_than_total_control(fmu_path):
    """The default EMG-based levels keep both reaction forces at t = 0 below total control's, as the paper
    reports of its EMG-based runs (Figure 6), the rule that sets the pushing muscles' level (docs/plant.md)."""
    from cosim.core.lockstep import run
    from cosim.core.scenario import paper_scenario
    forces = {c: run(paper_scenario(c, "5g", write_outputs=False, fmu_path=fmu_path, t_end=0.0))
              .summary["force_at_t0_N"] for c in ("braced", "braced_emg")}
    for contact in ("hand_r", "hand_l", "foot_r", "foot_l"):
        assert 0.0 < forces["braced_emg"][contact] < forces["braced"][contact], (contact, forces)


def test_emg_file_errors_name_the_problem(tmp_path):
    from cosim.core.lockstep import load_constant_activations
    from cosim.core.parameters import FmuError
    bad = tmp_path / "emg.csv"
    bad.write_text("muscle,activation\nA,0.2\nA,0.3\n")
    with pytest.raises(FmuError, match="listed twice"):
        load_constant_activations(bad, ["A"])
    bad.write_text("muscle,activation\nA,0.2\n")
    with pytest.raises(FmuError, match="no level for 1 muscles, first 'B'"):
        load_constant_activations(bad, ["A", "B"])
    bad.write_text("muscle,activation\nA,1.5\n")
    with pytest.raises(FmuError, match=r"in \[0, 1\]"):
        load_constant_activations(bad, ["A"])


def test_a_cadaver_with_its_elbows_flexed_90_deg_keeps_its_energy(fmu_path):
    """The energy check of validate, for the cadaver at 5 G with the elbows at 90 deg (within their range of
    motion). With the joint torques about the proximal frame's axes (not conjugate to the rotation vector's
    components at large rotations) its forearm spun past the pronation stop and its energy jumped from about
    250 to 1550 J at the run's end; mapped by the rotation vector's Jacobian it holds."""
    from cosim.core.lockstep import run
    from cosim.core.scenario import paper_scenario
    s = paper_scenario("cadaver", "5g", write_outputs=False, fmu_path=fmu_path)
    elbows = {f"elbow_{side}.extension_flexion": -90.0 for side in "rl"}
    r = run(s.replace(plant_options={**s.plant_options, "initial_posture": elbows}))
    rise = energy_rise(r.timeseries, r.summary["pulse_end_s"])
    assert rise is not None and rise <= ENERGY_RISE_LIMIT, rise
