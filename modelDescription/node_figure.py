"""The nodes-mode wiring figure of the FMU's documentation, drawn from the plant's own bodies.

    python -m modelDescription.node_figure OUT.png

Three panels: the anatomical reference posture seen from the right and from the front, with every body
part's frame (X red, Y green, Z blue) and its three nodes as the occupant plant places them, and a
body part of a finite-element mesh whose nodes are not on orthogonal axes (what the FMU accepts and
what it does not). The body geometry is `modelDescription.body.build_segments()` (de Leva 1996 scaled to the
Hybrid III 50th male, see modelDescription/body.py), so the figure follows the plant when the plant changes.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Node spacing of the figure's frames: the plant's nodes 2 and 3 sit 0.1 m from node 1 along X and Y.
FIGURE_NODE_SPACING = 0.1
TERMINAL_BODIES = ("head", "hand_r", "hand_l", "foot_r", "foot_l")


@dataclass(frozen=True)
class ReferenceBody:
    name: str
    parent: str | None
    origin: np.ndarray        # node 1: proximal joint centre (pelvis: mid-hip), global coordinates (m)
    end: np.ndarray           # a point to draw the segment to (its child's joint or its centre of mass)


def reference_posture() -> dict[str, ReferenceBody]:
    """Body origins in the anatomical reference posture, where every body frame equals the global
    frame (X anterior, Y superior, Z to the right) and every joint angle is 0. Origin: mid-hip. A body part's
    origin (node 1) is its proximal pivot (thorax: the thoracic pivot; head: the upper cervical pivot); the
    plant's own links between body parts (neck link, abdomen) are drawn, not given nodes."""
    from modelDescription.tables import default_tables
    from modelDescription.body import build_segments

    segments = build_segments()
    parts = set(default_tables().bodies)
    design: dict[str, np.ndarray] = {}          # origin of each segment's design frame (modelDescription/body.py)

    def design_origin(name: str) -> np.ndarray:
        if name not in design:
            s = segments[name]
            design[name] = np.zeros(3) if s.parent is None else design_origin(s.parent) + s.joint_pos - s.pivot
        return design[name]

    def origin(name: str) -> np.ndarray:
        return design_origin(name) + segments[name].pivot

    bodies = {}
    for name, s in segments.items():
        if name not in parts:
            continue
        children = [c for c in segments.values() if c.parent == name and not c.name.startswith("scapula")]
        if name in TERMINAL_BODIES or not children:
            end = origin(name) + 2.0 * (s.com - s.pivot)
        elif name == "thorax":
            end = origin("head")
        elif name == "pelvis":
            end = origin("thorax")
        else:
            end = origin(children[0].name)
        parent = s.parent
        while parent is not None and parent not in parts:      # the body part above the plant's own links
            parent = segments[parent].parent
        bodies[name] = ReferenceBody(name, parent, origin(name), end)
    return bodies


def _arrow(ax, start, vector, color, width=1.6) -> None:  # noqa: ANN001 - matplotlib axes
    ax.annotate("", xy=(start[0] + vector[0], start[1] + vector[1]), xytext=(start[0], start[1]),
                arrowprops={"arrowstyle": "-|>", "color": color, "lw": width, "shrinkA": 0, "shrinkB": 0})


def _out_of_page(ax, point, color) -> None:  # noqa: ANN001 - an axis pointing at the viewer
    ax.plot(point[0], point[1], "o", ms=7, mfc="white", mec=color, mew=1.4, zorder=5)
    ax.plot(point[0], point[1], ".", ms=3, color=color, zorder=6)


def _posture_panel(ax, bodies: dict[str, ReferenceBody], view: str) -> None:  # noqa: ANN001
    """view 'side' (from the right: X to the right, Y up, Z at the viewer) or 'front' (seen from the front:
    the body's right on the viewer's left, Y up, X at the viewer)."""
    d = FIGURE_NODE_SPACING
    project = (lambda p: (p[0], p[1])) if view == "side" else (lambda p: (-p[2], p[1]))
    for b in bodies.values():
        o, e = project(b.origin), project(b.end)
        ax.plot([o[0], e[0]], [o[1], e[1]], color="0.55", lw=5, solid_capstyle="round", alpha=0.45, zorder=1)
    for b in bodies.values():
        o = project(b.origin)
        if view == "side":
            _arrow(ax, o, (d, 0.0), "tab:red")
            _arrow(ax, o, (0.0, d), "tab:green")
            _out_of_page(ax, o, "tab:blue")
            ax.plot(o[0] + d, o[1], "s", ms=4, color="tab:red", zorder=6)
        else:
            _arrow(ax, o, (-d, 0.0), "tab:blue")
            _arrow(ax, o, (0.0, d), "tab:green")
            _out_of_page(ax, o, "tab:red")
        ax.plot(o[0], o[1] + d, "^", ms=5, color="tab:green", zorder=6)
        ax.plot(o[0], o[1], "o", ms=3.5, color="black", zorder=7)
    groups: dict[tuple[float, float], list[str]] = {}     # bodies whose origins coincide in this view
    for b in bodies.values():
        if view == "side" and b.name.endswith("_l"):
            continue
        o = project(b.origin)
        key = next((k for k in groups if abs(k[0] - o[0]) < 0.04 and abs(k[1] - o[1]) < 0.04), (o[0], o[1]))
        groups.setdefault(key, []).append(b.name.replace("_r", "_r/_l") if view == "side" else b.name)
    for (x, y), names in groups.items():
        text = ", ".join(names)
        if view == "front" and abs(x) < 0.04:      # mid-line bodies: label centred below
            above = "head" in names                # below the head's nodes sit the shoulders
            ax.text(x, y + (0.13 if above else -0.03), text, fontsize=7, color="0.15", zorder=8, ha="center",
                    va="bottom" if above else "top", backgroundcolor="white" if above else "none")
            continue
        left = view == "side" or x < 0.0
        ax.text(x + (-0.02 if left else 0.02), y - 0.012, text, fontsize=7, color="0.15", zorder=8,
                ha="right" if left else "left", va="top")
    ax.set_xlim(*((-0.55, 0.3) if view == "side" else (-0.5, 0.5)))
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.25)
    if view == "side":
        ax.set_title("(a) reference posture, seen from the right", fontsize=10)
        ax.set_xlabel("X: anterior (m)  [Z, to the body's right, points at you]")
    else:
        ax.set_title("(b) reference posture, seen from the front", fontsize=10)
        ax.set_xlabel("body's right  \u2190  Z (m)  [X, anterior, points at you]")
        ax.xaxis.set_major_formatter(lambda v, _: f"{abs(v) if abs(v) < 1e-9 else -v:g}")
    ax.set_ylabel("Y: superior (m), origin mid-hip")


def non_orthogonal_example() -> dict[str, np.ndarray]:
    """Three mesh nodes of the right forearm in the reference posture that are not on orthogonal axes,
    and one wrong choice for node 3 (on the -Y side). Body coordinates = global in this posture."""
    n1 = np.array([0.012, -0.214, 0.215])
    return {"node1": n1,
            "node2": n1 + 0.037 * np.array([1.0, 0.0, 0.0]),                      # on +X, any distance
            "node3": n1 + 0.081 * np.array([np.cos(1.0), np.sin(1.0), 0.0]),       # in the XY plane, 57 deg off X
            "wrong3": n1 + 0.06 * np.array([np.cos(-0.7), np.sin(-0.7), 0.0])}    # -Y side: flips Y and Z


def _mesh_panel(ax) -> None:  # noqa: ANN001
    ex = non_orthogonal_example()
    n1 = ex["node1"]
    rel = {k: (v - n1)[:2] * 1000 for k, v in ex.items()}   # mm in the body's XY plane, node 1 at 0
    rng = np.random.default_rng(3)
    mesh = rng.uniform([-30, -45], [75, 95], (160, 2))        # the other nodes of a mesh, for illustration
    ax.fill_between([-40, 85], 0, 105, color="tab:green", alpha=0.07, zorder=0)
    ax.text(-36, 100, "node 3 anywhere here: Y > 0, in the body's XY plane,\nnot on the X line",
            fontsize=7, va="top", color="darkgreen")
    ax.plot(mesh[:, 0], mesh[:, 1], ".", color="0.7", ms=3, zorder=1)
    ax.axhline(0.0, color="tab:red", lw=0.8, ls=":", zorder=1)
    ax.text(-38, 2, "X line through node 1", fontsize=7, color="tab:red", ha="left", va="bottom")
    _arrow(ax, (0, 0), (50, 0), "tab:red", 2.0)
    _arrow(ax, (0, 0), (0, 50), "tab:green", 2.0)
    _out_of_page(ax, (0, 0), "tab:blue")
    ax.text(52, 2, "X", color="tab:red", fontsize=9, va="bottom")
    ax.text(2, 52, "Y = Z \u00d7 X", color="tab:green", fontsize=9)
    ax.annotate("", xy=rel["node3"], xytext=(0, 0),
                arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 1.0, "ls": "--"})
    for key, marker, color, text in (("node1", "o", "black", "node 1 (origin)"),
                                     ("node2", "s", "tab:red", "node 2: on +X,\nany distance"),
                                     ("node3", "^", "tab:green", "node 3: 57\u00b0 off X, accepted"),
                                     ("wrong3", "x", "tab:purple", "NOT node 3: Y < 0 turns\nthe frame 180\u00b0 about X")):
        p = rel[key]
        ax.plot(p[0], p[1], marker, ms=8 if marker != "x" else 10, color=color, mew=2, zorder=5)
        below = key in ("node2", "wrong3")
        ax.text(p[0] + 3, p[1] + (-5 if below else 4), text, fontsize=7.5, color=color, va="top" if below else "bottom")
    ax.set_xlim(-40, 85)
    ax.set_ylim(-55, 105)
    ax.set_aspect("equal")
    ax.set_title("(c) forearm_r on a mesh: non-orthogonal nodes", fontsize=10)
    ax.set_xlabel("body X (mm from node 1)")
    ax.set_ylabel("body Y (mm from node 1)")


def draw(path: Path) -> Path:
    """Write the figure as PNG to `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    bodies = reference_posture()
    fig, axes = plt.subplots(1, 3, figsize=(15, 7.2), gridspec_kw={"width_ratios": [0.85, 1.0, 0.95]})
    _posture_panel(axes[0], bodies, "side")
    _posture_panel(axes[1], bodies, "front")
    _mesh_panel(axes[2])
    legend = [Line2D([], [], color="black", marker="o", ls="", label="node 1 = origin of the body frame"),
              Line2D([], [], color="tab:red", marker="s", ls="", label="node 2: on the body's +X (anterior) axis"),
              Line2D([], [], color="tab:green", marker="^", ls="", label="node 3: in the XY plane, +Y side (superior)"),
              Line2D([], [], color="tab:red", lw=2, label="X (anterior)"),
              Line2D([], [], color="tab:green", lw=2, label="Y (superior)"),
              Line2D([], [], color="tab:blue", lw=2, label="Z = X \u00d7 Y (to the body's right)")]
    fig.legend(handles=legend, loc="lower center", ncol=3, fontsize=8.5, frameon=False)
    fig.suptitle("Nodes mode: body frames and nodes in the anatomical reference posture (all 36 joint angles 0); "
                 "nodes 2 and 3 drawn 0.1 m from node 1", fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 0.96))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


if __name__ == "__main__":
    draw(Path(sys.argv[1]))
