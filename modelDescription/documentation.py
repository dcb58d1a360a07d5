"""The FMU's documentation/index.html: everything a user holding only the FMU needs to wire it.

Written by `modelDescription.generate` from the same variable list as modelDescription.xml, with the
nodes-mode figure of `modelDescription.node_figure` embedded (and written beside it as nodes.png).
The page stands alone: it cites its sources by full reference and points to no file outside the FMU.
"""
from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from modelDescription.tables import BOX_COMPONENTS, SIGMOID_B, SIGMOID_S, Tables

PAPER_TITLE = ("A study of muscle control with two feedback controls for posture and reaction force for more "
               "accurate prediction of occupant kinematics in low-speed frontal impacts")
PAPER_CITATION = (f"\u201c{PAPER_TITLE}\u201d (muscle controller for THUMS version 5, the Total HUman Model for "
                  "Safety, validated against the frontal sled tests of Beeman et al. 2012)")
LICENSE = "Apache-2.0"
COPYRIGHT = "Copyright 2026 the MuscleController contributors"
AUTHOR = "the MuscleController contributors"
DE_LEVA = ("de Leva P. (1996) \u201cAdjustments to Zatsiorsky-Seluyanov\u2019s segment inertia parameters\u201d, "
           "Journal of Biomechanics 29(9):1223\u20131230")
BEEMAN = ("Beeman S.M., Kemper A.R., Madigan M.L., Franck C.T., Loftus S.C. (2012) \u201cOccupant kinematics in "
          "low-speed frontal sled tests: human volunteers, Hybrid III ATD, and PMHS\u201d, "
          "Accident Analysis and Prevention 47:128\u2013139")

_CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;line-height:1.45;color:#222}
table{border-collapse:collapse;margin:0.6em 0} td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%;
vertical-align:top} th{background:#eee;text-align:left} code,pre{font-family:ui-monospace,monospace;font-size:92%}
pre{background:#f6f6f6;padding:0.6em;overflow-x:auto} h2{border-bottom:1px solid #ddd;margin-top:1.8em}
img{max-width:100%} .note{background:#fff8e0;border-left:4px solid #e0b000;padding:0.4em 0.8em}
nav li{display:inline;margin-right:1em}"""


def _table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "\n".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>\n{body}\n</table>"


def _vec(v: np.ndarray, digits: int = 4) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def joint_table_html(t: Tables) -> str:
    """Joint rotation -> proximal and distal body, rotation-vector component and sign, positive motion."""
    rows = [[str(r.index), f"<code>joint.{html.escape(r.name)}</code>", html.escape(r.proximal),
             html.escape(r.distal), r.axis, f"{int(r.sign):+d}", html.escape(r.positive_motion),
             html.escape(r.negative_motion)] for r in t.joints.itertuples()]
    return _table(["j", "input", "proximal body (frame of the vector)", "distal body", "component", "sign",
                   "+ direction", "\u2212 direction"], rows)


def worked_example_html(t: Tables) -> str:
    """The non-orthogonal nodes of the figure, through the FMU's own frame construction (modelDescription.kinematics,
    the numpy twin of the C code, equal to 1e-12 in the test suite)."""
    from modelDescription.node_figure import non_orthogonal_example
    from modelDescription.kinematics import body_frames

    ex = non_orthogonal_example()
    good = body_frames(np.array([[ex["node1"], ex["node2"], ex["node3"]]]), ["forearm_r"])[0]
    wrong = body_frames(np.array([[ex["node1"], ex["node2"], ex["wrong3"]]]), ["forearm_r"])[0]
    x1, y1 = ex["node2"] - ex["node1"], ex["node3"] - ex["node1"]
    angle = np.degrees(np.arccos(x1 @ y1 / np.linalg.norm(x1) / np.linalg.norm(y1)))
    rows = [[f"node.forearm_r.{k}.x|y|z", _vec(ex[f"node{k}"])] for k in (1, 2, 3)]
    return f"""<p>Worked example (panel c of the figure): three nodes of a right-forearm mesh in the reference
posture, where the body frame is the global frame. Node 2 is 37 mm from node 1 along X; node 3 is 81 mm away at
{angle:.0f}&deg; from X (not 90&deg;) in the XY plane.</p>
{_table(["input", "value (m)"], rows)}
<p>The FMU builds X = {_vec(good[:, 0], 6)}, Y = {_vec(good[:, 1], 6)}, Z = {_vec(good[:, 2], 6)}: the identity,
so every joint angle of this body is exactly what it would be with orthogonal nodes. With node 3 on the &minus;Y
side instead, at {_vec(ex["wrong3"])}, it builds Y = {_vec(wrong[:, 1], 3)}, Z = {_vec(wrong[:, 2], 3)}: the frame
turned by 180&deg; about X, and the joint angles of the elbow and the wrist jump by &pi;.</p>"""


def documentation_html(t: Tables, blocks: list, enumerations: dict, model_version: str, source_files: list[str],
                       figure_png: bytes, fmi_version: str = "2.0") -> str:
    """The whole page. `blocks` is generate.variable_list(t); `figure_png` the bytes of the nodes figure."""
    e = html.escape
    fmi = "fmi3" if fmi_version.startswith("3") else "fmi2"     # function prefix of the standard
    binaries = "binaries/x86_64-linux" if fmi == "fmi3" else "binaries/linux64"
    type_names = {"Real": "Float64", "Integer": "Int32"} if fmi == "fmi3" else {}
    build_files = "listed in <code>sources/buildDescription.xml</code>" if fmi == "fmi3" else \
        "listed under <code>SourceFiles</code> in <code>modelDescription.xml</code>"
    rows = []
    for b in blocks:
        for k, name in enumerate(b.names):
            start = "" if b.starts is None else str(b.starts[k])
            rows.append(f"<tr><td><code>{e(name)}</code></td><td>{b.base + k}</td><td>{e(b.declared_type or type_names.get(b.type, b.type))}"
                        f"</td><td>{e(b.causality)}</td><td>{e(b.variability)}</td><td>{e(b.unit or '')}</td>"
                        f"<td>{e(start)}</td><td>{e(b.descriptions[k] if b.descriptions else '')}</td></tr>")
    enums = "".join(f"<li><b>{e(n)}</b>: " + ", ".join(f"<code>{e(i)}</code> = {v} ({e(d)})" for i, v, d in items)
                    + "</li>" for n, items in enumerations.items())
    forces = t.forces
    boxes: dict[str, list[str]] = {}      # identical boxes described once
    for h, r in zip(t.force_names, forces.itertuples()):
        boxes.setdefault(f"E = {r.box_E_Pa / 1e6:g} MPa, A = {r.box_A_m2 * 1e6:g} mm&sup2;, l = {r.box_l_m * 1e3:g} mm, "
                         f"E&middot;A/l = {r.box_E_Pa * r.box_A_m2 / r.box_l_m / 1e3:g} kN/m", []).append(h)
    stiffness = [f"{', '.join(hs)}: {text}" for text, hs in boxes.items()]
    figure = base64.b64encode(figure_png).decode("ascii")
    files = " ".join(f"sources/{f}" for f in source_files)
    n_nodes = len(t.node_input_names())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>MuscleController {e(model_version)}</title>
<style>{_CSS}</style></head><body>
<h1>MuscleController {e(model_version)} &mdash; an active-muscle controller for occupant safety simulation</h1>
<p>FMI {fmi_version} Co-Simulation FMU. It implements the muscle controller of the paper {e(PAPER_CITATION)}:
posture PID control of 36 joint rotations (Eq. 1), a sigmoid mapping to {t.n_muscles} muscle activations
(Eq. 2, S = {SIGMOID_S}, B = {SIGMOID_B}), PID control of the reaction forces at the steering wheel and the pedals
(Eq. 3&ndash;4), and their sum (Eq. 5). Inputs: joint angles, or the coordinates of three nodes per body part;
reaction forces, or the deformations of four small elastic boxes. Outputs: the activations, in [0, 1], for the
Hill-type muscles of a human body model. License {LICENSE}; {e(COPYRIGHT)}.</p>
<nav><ul><li><a href="#wiring">Wiring</a></li><li><a href="#units">Units and signs</a></li>
<li><a href="#nodes">Nodes mode</a></li><li><a href="#joints">Joint table</a></li><li><a href="#box">Box mode</a></li>
<li><a href="#step">Step semantics</a></li><li><a href="#physiology">Delay and activation dynamics</a></li>
<li><a href="#errors">Errors</a></li><li><a href="#build">Building from
sources</a></li><li><a href="#variables">Variables</a></li><li><a href="#cite">License and citation</a></li></ul></nav>

<h2 id="wiring">Wiring: which inputs, in which mode</h2>
{_table(["parameter (fixed)", "value", "inputs read", "ignored"], [
    ["<code>input_mode</code>", "<code>angles</code> (default)", "<code>joint.*</code>: 36 joint angles (rad)",
     "<code>node.*</code>"],
    ["", "<code>nodes</code>", f"<code>node.&lt;body&gt;.&lt;1|2|3&gt;.&lt;x|y|z&gt;</code>: {n_nodes} node "
     "coordinates (m); the FMU computes the joint angles", "<code>joint.*</code>"],
    ["<code>force_mode</code>", "<code>direct</code> (default)", "<code>force.*</code>: 4 resultant reaction "
     "forces (N)", "<code>box.*</code>"],
    ["", "<code>box</code>", "<code>box.&lt;contact&gt;.&lt;axial|shear_1|shear_2&gt;</code>: 12 box deformations "
     "(m); the FMU computes the forces", "<code>force.*</code>"],
    ["<code>mode</code>", "<code>none</code> | <code>posture</code> | <code>total</code> (default)",
     "none: all activations 0 (a cadaver); posture: Eq. 1&ndash;2 (a relaxed occupant); total: Eq. 1&ndash;5 "
     "(a braced occupant)", ""]])}
<p>Set the fixed parameters before <code>{fmi}ExitInitializationMode</code>, and the inputs of the initial state
before it too: with <code>posture.target_from_initial = true</code> (the default, as in the paper) the posture
targets are the joint angles at that moment, so the controller holds the initial posture. Contacts:
<code>hand_r</code>, <code>hand_l</code> (steering-wheel rim under each hand), <code>foot_r</code>,
<code>foot_l</code> (pedal or foot plate under each foot). Map each activation output
<code>activation.&lt;muscle&gt;</code> to the muscle of the same name in your model (suffix <code>_R</code>/<code>_L</code>
= right/left).</p>

<h2 id="units">Units and sign conventions</h2>
{_table(["inputs", "unit", "convention"], [
    ["<code>joint.*</code>", "rad", "+ = the first-named motion of the name, on both sides (e.g. "
     "<code>knee_r.flexion_extension</code> &gt; 0 is flexion); 0 in the anatomical reference posture; the exact "
     "definition is the node convention below"],
    ["<code>force.*</code>", "N", "magnitude of the resultant contact force between hand and wheel rim, foot and "
     "pedal: &ge; 0, 0 without contact. The controller uses target &minus; force as the error, so a (non-physical) "
     "negative value acts as a force further below the target"],
    ["<code>box.*.axial</code>", "m", "change of the box length perpendicular to the contact surface; compression "
     "positive by convention. Only magnitudes enter: F = E&middot;A/l&middot;&Delta;l is squared in the resultant, so "
     "a tool that reports compression as negative needs no sign change &mdash; but a box in tension (a hand pulling "
     "away) also yields a positive force: give 0 when the contact opens"],
    ["<code>box.*.shear_1|shear_2</code>", "m", "the two shear deformations of the box in the contact plane, in "
     "any two orthogonal directions and either sign (only their squares enter)"],
    ["<code>node.*</code>", "m", "global coordinates in one right-handed frame shared by all nodes; which frame does "
     "not matter (the angles are invariant to a rigid motion of all nodes), nor does the length unit (only "
     "directions enter). A left-handed (mirrored) frame mirrors every angle: do not use one"]])}
<p>Outputs: <code>activation.*</code> 1 (in [0, 1]); <code>posture.u.*</code>, <code>force.v.*</code> 1 (the PID
control signals u<sub>j</sub>, v<sub>h</sub> of Eq. 1 and 3); <code>posture.angle.*</code> rad and
<code>force.measured.*</code> N (what the controller used in the last step: read them back to check your
wiring). Parameters: gains in 1/rad, 1/(rad&middot;s), s/rad (posture) and 1/N, 1/(N&middot;s), s/N (force); targets
in rad and N; box E in Pa, A in m&sup2;, l in m. Time in s.</p>

<h2 id="nodes">Nodes mode: three nodes per body part</h2>
<p>A finite-element crash tool knows node coordinates, not joint angles. With <code>input_mode = nodes</code> the
FMU computes the 36 joint angles from three nodes on each of the 17 body parts (the paper, Methods, steps 1&ndash;5):
{", ".join(f"<code>{b}</code>" for b in t.bodies)}. Pick the nodes on the part's bone (a rigid or stiff part, not
skin or flesh), so the frame moves with the bone.</p>
<p><img src="data:image/png;base64,{figure}" alt="Body frames and nodes in the reference posture, and a
non-orthogonal choice of nodes on a mesh"></p>
<p>The figure (also as <code>nodes.png</code> next to this page) shows the body parts in the anatomical reference
posture (standing, arms hanging, palms forward, feet flat; segment lengths of a 50th-percentile male after
{e(DE_LEVA)}), each with its frame and its three nodes as the reference occupant places them: node 1 at the
proximal joint centre (pelvis: the mid-point of the hip joint centres), nodes 2 and 3 0.1 m along X and Y.</p>
<h3>How the FMU builds a body frame from nodes n1, n2, n3</h3>
<p>X<sub>1</sub> = n2 &minus; n1, Y<sub>1</sub> = n3 &minus; n1; X = X<sub>1</sub>/|X<sub>1</sub>|;
Z = (X<sub>1</sub> &times; Y<sub>1</sub>)/|X<sub>1</sub> &times; Y<sub>1</sub>|; Y = Z &times; X. The rotation
matrix of the body has the columns X, Y, Z. For each joint, the rotation of the distal body relative to the
proximal one, R = R<sub>prox</sub><sup>T</sup>&middot;R<sub>dist</sub>, becomes a Cartesian rotation vector
(axis &times; angle, angle in [0, &pi;]) expressed in the proximal frame; joint angle j = <code>joint.&lt;j&gt;.sign</code>
&times; component <code>joint.&lt;j&gt;.axis</code> of its joint's vector (table below).</p>
<p><b>Beyond 180&deg;.</b> Nodes give a rotation, not its history, so in <code>nodes</code> mode the FMU takes the
principal branch of the logarithm (the quaternion with w &ge; 0): a joint turned through 180&deg; about an axis
reads, past that point, as the rotation of 360&deg; minus its angle about the opposite axis, i.e. its rotation
vector r jumps to &minus;r&middot;(2&pi; &minus; |r|)/|r|, and the posture error and the activations jump with it.
Only composite rotations of 180&deg; and more reach it (a shoulder can). In <code>angles</code> mode the FMU takes
the angles as given, at any magnitude: an importer that follows each joint's rotation vector continuously
through 180&deg; (as the reference occupant does, on the chart of its last quaternion) passes those.</p>
<h3>What the FMU needs from your nodes</h3>
<ul>
<li><b>Convention.</b> In the reference posture every body frame has X anterior, Y superior (along the long axis
for limb segments; for the feet X runs from heel to toe and Y is the upward normal of the sole) and
Z = X &times; Y to the body's right, for left and right parts alike. Then every joint angle is 0 in the reference posture, and the signs of the joint
table give the anatomical + directions.</li>
<li><b>Node 1</b>: any node of the part. It is the origin only; the angles do not depend on where it is.</li>
<li><b>Node 2</b>: on the part's +X axis through node 1, at any distance (it fixes X exactly). If your mesh has no
node there, add one that moves rigidly with the bone (an extra node constrained to the bone part).</li>
<li><b>Node 3</b>: anywhere in the part's XY plane through node 1 on the +Y side of the X line (it only fixes the
plane and the side); X<sub>1</sub> and Y<sub>1</sub> need <b>not</b> be orthogonal. Node 3 on the &minus;Y side
turns the frame 180&deg; about X; node 3 out of the plane tilts the frame about X by the angle it makes with the
plane.</li>
<li><b>Not allowed</b> (an error naming the body part and the nodes): coincident nodes, three collinear nodes
(sine of the angle between X<sub>1</sub> and Y<sub>1</sub> below 1e-9), a non-finite coordinate.</li>
<li><b>Misalignment.</b> If a frame is turned by a small angle &delta; from the convention, a fraction of about
sin &delta; of each rotation leaks into the other two components of its joint (5&deg; &rarr; 9 %). Constant
offsets of the angles themselves cost nothing while the targets are the initial angles
(<code>posture.target_from_initial = true</code>).</li>
<li><b>Another convention</b> (e.g. nodes along a segment's long axis as X): if your frames are a fixed
permutation of the convention, set <code>joint.&lt;j&gt;.axis</code> (0 = x, 1 = y, 2 = z) and
<code>joint.&lt;j&gt;.sign</code> (&plusmn;1) for each rotation so that each picks the right component with the
right sign.</li>
</ul>
{worked_example_html(t)}
<p>Check your wiring: initialize with the model in its initial posture and read <code>posture.angle.*</code>;
they are the angles the FMU computed. In a posture close to the reference posture they are close to 0; a value
near &plusmn;&pi; means a node 3 on the wrong side.</p>

<h2 id="joints">Joint table: which body is proximal</h2>
<p>The rotation vector of a joint is expressed in the frame of its proximal body. The scapula (shoulder girdle)
and the upper arm are both defined relative to the thorax, as in the paper.</p>
{joint_table_html(t)}

<h2 id="box">Box mode: reaction forces from elastic boxes</h2>
<p>A crash tool that cannot output contact forces can place a small linear-elastic box between each hand and the
wheel rim and each foot and its pedal (rotations of the contact surfaces constrained at the wheel and the pedals),
and give its deformations: axial &Delta;l perpendicular to the contact surface and two shears &Delta;x<sub>1</sub>,
&Delta;x<sub>2</sub>. The FMU computes F = E&middot;A/l&middot;&Delta;l (Eq. A1), Q<sub>k</sub> =
E&middot;A/(2l)&middot;&Delta;x<sub>k</sub> (Eq. A2, Poisson's ratio 0) and the resultant
&radic;(F&sup2; + Q<sub>1</sub>&sup2; + Q<sub>2</sub>&sup2;), which enters Eq. 3. Set <code>box.&lt;contact&gt;.E|A|l</code>
to your boxes' values; the defaults are a 50 mm &times; 50 mm &times; 20 mm rubber-like pad (our choice; the paper
gives no box data): {"; ".join(stiffness)}.</p>

<h2 id="step">Step semantics and timing</h2>
<p><code>{fmi}DoStep(t<sub>n</sub>, h)</code> samples the inputs set since the previous step as the state at
t<sub>n</sub> and performs step n = 0, 1, &hellip;:</p>
<ul>
<li>e<sub>j</sub> = &theta;*<sub>j</sub> &minus; &theta;<sub>j</sub> (targets &theta;* = the joint angles at
<code>{fmi}ExitInitializationMode</code> when <code>posture.target_from_initial</code> is true, else
<code>posture.target.*</code>); &epsilon;<sub>h</sub> = F*<sub>h</sub> &minus; F<sub>h</sub>.</li>
<li>I<sub>n</sub> = I<sub>n&minus;1</sub> + e<sub>n</sub>&middot;h<sub>n</sub> (I<sub>&minus;1</sub> = 0: the error held
over [t<sub>n</sub>, t<sub>n</sub> + h<sub>n</sub>]); D<sub>n</sub> = (e<sub>n</sub> &minus; e<sub>n&minus;1</sub>) /
(t<sub>n</sub> &minus; t<sub>n&minus;1</sub>) for n &ge; 1, D<sub>0</sub> = 0; likewise for &epsilon;.</li>
<li>u<sub>j</sub> = kP&middot;e + kI&middot;I + kD&middot;D (Eq. 1); v<sub>h</sub> likewise (Eq. 3);
w<sub>i</sub> = &Sigma;<sub>j</sub> R<sub>ij</sub>&middot;u<sub>j</sub>; s<sub>i</sub> = 1/(1 + exp(&minus;S&middot;w<sub>i</sub> + B));
a<sub>posture,i</sub> = A0<sub>i</sub> + C<sub>i</sub>&middot;s<sub>i</sub> (Eq. 2); a<sub>force,i</sub> =
&Sigma;<sub>h</sub> P<sub>ih</sub>&middot;v<sub>h</sub> (Eq. 4); a<sub>total,i</sub> = a<sub>posture,i</sub> +
a<sub>force,i</sub> (Eq. 5). The output is the mode's activation clamped to [0, 1] (<code>none</code>: 0).</li>
<li>When the call returns, the outputs hold that result: no direct feedthrough. Apply them over
[t<sub>n</sub>, t<sub>n</sub> + h]: the controller then acts with a sample-and-hold delay between 0 and h. After
initialization, the outputs are the same formulas evaluated from the initial inputs with I = D = 0.</li>
<li>h may change from step to step (<code>canHandleVariableCommunicationStepSize</code>); the default experiment
uses 1 ms. Gains, targets and the sigmoid constants are tunable between steps; modes, box dimensions, axis/sign
and the muscle table are fixed. FMU states can be saved, restored and serialized.</li>
</ul>

<h2 id="physiology">Neural delay and activation dynamics (beyond the paper; off by default)</h2>
<p>The paper's controller acts instantly. Two fixed parameter groups add what real occupants have; with their
defaults the FMU computes exactly the paper's controller.</p>
<ul>
<li><b>Neural delay</b>, per feedback path: <code>delay.posture</code> (joint-angle errors) and
<code>delay.force</code> (reaction forces), in s, &ge; 0. The end of initialization records the initial inputs as
the sample at t<sub>start</sub>; every <code>fmi2DoStep(t<sub>n</sub>, h<sub>n</sub>)</code> records the sample
(t<sub>n</sub>, joint angles, forces). Step n uses, per path with delay d, the most recently recorded sample
s<sub>n</sub> with t(s<sub>n</sub>) &le; t<sub>n</sub> &minus; d + 10<sup>&minus;9</sup>&middot;max(1, |t<sub>n</sub>|)
(the initial inputs before t<sub>start</sub> + d). e<sub>n</sub> comes from s<sub>n</sub>; I<sub>n</sub> =
I<sub>n&minus;1</sub> + e<sub>n</sub>&middot;h<sub>n</sub>; D<sub>n</sub> = (e<sub>n</sub> &minus; e<sub>n&minus;1</sub>) /
(t(s<sub>n</sub>) &minus; t(s<sub>n&minus;1</sub>)) when s<sub>n</sub> is a new, later sample, D<sub>n&minus;1</sub> when
the same sample is used again. <code>posture.angle.*</code> and <code>force.measured.*</code> report the delayed
values used.</li>
<li>The FMU only sees communication points: the effective delay is d rounded up to the importer's grid (with
constant h &ge; d, one step). Use h &le; d/10 when the delay matters.</li>
<li>The history is a ring of <code>delay.buffer_length</code> samples (Integer, &ge; 2, default 4096), allocated at
initialization only when a delay is set. A step that needs an older sample fails with an error naming the delay,
the step and the length it would need (about d/h + 2). The history is part of the FMU state.</li>
<li><b>Activation dynamics</b>: <code>activation.dynamics</code> = <code>off</code> (default) | <code>first_order</code>.
With first_order, <code>excitation.&lt;muscle&gt;</code> carries u<sub>n</sub> (the clamped sum of Eq. 5) and
<code>activation.&lt;muscle&gt;</code> carries a<sub>n+1</sub> = u<sub>n</sub> + (a<sub>n</sub> &minus; u<sub>n</sub>)&middot;exp(&minus;h<sub>n</sub>/&tau;),
&tau; = <code>activation.tau_act</code> (default 10 ms) when u<sub>n</sub> &gt; a<sub>n</sub>, else
<code>activation.tau_deact</code> (default 40 ms) (Thelen 2003, J Biomech Eng 125:70&ndash;77): the exact solution for
u held over the step, stable for any h; a<sub>0</sub> = u<sub>0</sub>. Wire <code>activation.*</code> to your muscles;
do not add activation dynamics of your own on top.</li>
</ul>

<h2 id="errors">Errors</h2>
<p>Every failure returns <code>{fmi}Error</code> and logs through the importer's logger a message naming the
variable, value or file line at fault: non-finite inputs (the state is unchanged, a retry works), degenerate nodes
(names the body part and nodes), unknown value references, a fixed parameter set after initialization, calls in
the wrong state, h &le; 0, a malformed muscle table. Log categories: <code>logStatusError</code>,
<code>logStatusWarning</code>, <code>logCalls</code>.</p>

<h2 id="build">Building from sources (a source FMU)</h2>
<p><code>{binaries}</code> holds a Linux build. For another platform compile the C99 sources in
<code>sources/</code> ({build_files}) against the FMI {fmi_version} headers (<code>{fmi}Functions.h</code> and its includes, from the FMI
standard) into a shared library named <code>MuscleController</code>, and link the C math library:</p>
<pre>cc -std=c99 -O2 -shared -fPIC -I sources -I FMI_HEADERS {files} -o MuscleController.so -lm   # Linux, macOS (.dylib)
cl /O2 /LD /I sources /I FMI_HEADERS {files.replace("/", chr(92))} /Fe:MuscleController.dll     # Windows (no -lm)</pre>
<p>No other library, no global mutable state, no allocation in a step. The muscle table is read at
initialization from <code>resources/muscles.csv</code>, or from the file named by the <code>muscle_table</code>
parameter (same format, same muscle names in the same order).</p>

<p>Without the math library the shared library leaves <code>atan2</code>, <code>cos</code>, <code>sin</code>,
<code>sqrt</code> and <code>exp</code> undefined and loads only into a process that already has libm (&ldquo;undefined
symbol: atan2&rdquo;). fmpy's compile links no library of its own: give it
<code>fmpy.build.build_platform_binary(unzipdir, cmake_options={{"CMAKE_C_STANDARD_LIBRARIES": "-lm"}})</code>.
Optional define: <code>MC_NO_AVX2</code> (no AVX2 path of the activation sums; the same results).</p>

<h2>Enumerated parameters</h2>
<p><code>mode</code>, <code>input_mode</code> and <code>force_mode</code> are Integer parameters (FMI 3.0: Int32), not
FMI Enumerations, so that every importer can set them; their declared types and descriptions give the
values:</p><ul>{enums}</ul>

<h2 id="variables">Variables</h2>
<table><tr><th>name</th><th>value reference</th><th>type</th><th>causality</th><th>variability</th><th>unit</th>
<th>start</th><th>description</th></tr>
{chr(10).join(rows)}
</table>

<h2 id="cite">License and citation</h2>
<p>{e(COPYRIGHT)}. Licensed under the Apache License, Version 2.0 (SPDX: {LICENSE}); you may not use this FMU
except in compliance with the License, a copy of which is at https://www.apache.org/licenses/LICENSE-2.0.
Distributed on an &ldquo;AS IS&rdquo; basis, without warranties or conditions of any kind.</p>
<p>When you publish results obtained with it, cite the paper whose controller it implements: {e(PAPER_CITATION)}.
Default gains, targets and sigmoid constants are the paper's (Results, &ldquo;Tuning of Control Parameters&rdquo;;
Methods). Sled tests: {e(BEEMAN)}. Anthropometry of the figure: {e(DE_LEVA)}.</p>
</body></html>
"""


def write_documentation(folder: Path, html_text_for) -> None:  # noqa: ANN001 - see generate.main
    """Draw the figure into `folder`/nodes.png and write `folder`/index.html from `html_text_for(png_bytes)`."""
    from modelDescription.node_figure import draw
    folder.mkdir(parents=True, exist_ok=True)
    png = draw(folder / "nodes.png").read_bytes()
    (folder / "index.html").write_text(html_text_for(png), encoding="utf-8")
