"""Figures like the paper's Figure 5 (head CG paths) and Figure 6 (steering and pedal forces), and the
validation report's figures. Plain data in (arrays, labels, colours), figure out: nothing here knows the
master or its results.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402

_COLORS = {"cadaver": "tab:gray", "relaxed": "tab:blue", "braced": "tab:red", "braced_emg": "tab:orange"}


# ---------------------------------------------------------------- report figures (plain data in, figure out)

def condition_color(condition: str) -> str | None:
    return _COLORS.get(condition)


def _legend_outside(ax) -> None:  # noqa: ANN001
    """Legend to the right of the axes, where it cannot cover a curve."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)


def head_paths_figure(paths: dict[str, tuple], colors: dict[str, str | None], title: str,
                      tests: dict[str, tuple] | None = None):  # noqa: ANN201 - Figure
    """Head CG paths (forward, downward excursion in mm) per label; downward drawn down (paper Figure 5).
    `tests`: test paths drawn dashed in black."""
    fig, ax = plt.subplots(figsize=(6.2, 4.4))
    for label, (fwd, down) in paths.items():
        ax.plot(fwd, down, label=label, color=colors.get(label))
    for label, (fwd, down) in (tests or {}).items():
        ax.plot(fwd, down, label=label, color="k", linestyle="--", linewidth=1)
    ax.set_xlabel("forward excursion (mm)")
    ax.set_ylabel("downward excursion (mm)")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    _legend_outside(ax)
    return fig


def force_histories_figure(time: dict[str, object], steering: dict[str, object], pedal: dict[str, object],
                           colors: dict[str, str | None], steering_target: float, pedal_target: float,
                           pulse_window: tuple[float, float], title: str):  # noqa: ANN201 - Figure
    """Steering force (both hands summed) and right pedal force (N) against time (s), the controller's
    targets as dotted lines and the pulse shaded (paper Figure 6)."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 3.8), sharex=True)
    for ax, curves, target, name in ((axes[0], steering, steering_target, "steering wheel (hands summed)"),
                                     (axes[1], pedal, pedal_target, "right pedal")):
        ax.axvspan(*pulse_window, color="0.9", label="pulse")
        for label, values in curves.items():
            ax.plot(time[label], values, label=label, color=colors.get(label))
        ax.axhline(target, color="k", linestyle=":", linewidth=1, label=f"target {target:.0f} N")
        ax.set_xlabel(f"time (s), pulse starts at {pulse_window[0]:g} s")
        ax.set_ylabel("resultant force (N)")
        ax.set_title(name, fontsize=10)
        ax.grid(True, alpha=0.3)
    _legend_outside(axes[1])
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def regional_excursions_figure(curves: dict[str, dict[str, tuple]], colors: dict[str, str | None],
                               pulse_window: tuple[float, float], title: str):  # noqa: ANN201 - Figure
    """Forward and downward excursions (mm) of every body region against time (s): one column per
    direction, one line style per region, one colour per label (condition)."""
    regions = list(dict.fromkeys(g for per in curves.values() for g in per))
    styles = ["-", "--", ":", "-.", (0, (5, 1)), (0, (1, 1)), (0, (3, 1, 1, 1))]
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 3.8), sharex=True)
    for label, per in curves.items():
        for k, g in enumerate(regions):
            if g not in per:
                continue
            t, fwd, down = per[g]
            style = styles[k % len(styles)]
            axes[0].plot(t, fwd, color=colors.get(label), linestyle=style, linewidth=1, label=f"{label}: {g}")
            axes[1].plot(t, down, color=colors.get(label), linestyle=style, linewidth=1, label=f"{label}: {g}")
    for ax, name in ((axes[0], "forward excursion (mm)"), (axes[1], "downward excursion (mm)")):
        ax.axvspan(*pulse_window, color="0.92")
        ax.set_xlabel(f"time (s), pulse starts at {pulse_window[0]:g} s")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    _legend_outside(axes[1])
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


ISO18571_INNER, ISO18571_OUTER = 0.05, 0.5   # ISO/TS 18571 corridor half-widths, fractions of max |test|


def test_comparison_figure(sim_time, sim, test_time, test, channel: str, title: str):  # noqa: ANN001, ANN201
    """A simulated channel against its test curve with the ISO/TS 18571 inner and outer corridors."""
    import numpy as np
    peak = float(np.max(np.abs(test)))
    fig, ax = plt.subplots(figsize=(5.6, 3.4))
    ax.fill_between(test_time, test - ISO18571_OUTER * peak, test + ISO18571_OUTER * peak, color="0.92",
                    label="outer corridor (50 %)")
    ax.fill_between(test_time, test - ISO18571_INNER * peak, test + ISO18571_INNER * peak, color="0.78",
                    label="inner corridor (5 %)")
    ax.plot(test_time, test, color="k", linewidth=1, label="test")
    ax.plot(sim_time, sim, color="tab:red", label="simulation")
    ax.set_xlabel("time (s)")
    unit = "N" if channel.startswith(("force.", "belt.", "seat.")) else ("rad" if channel.startswith("angle.") else "m")
    ax.set_ylabel(f"{channel} ({unit})")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    return fig
