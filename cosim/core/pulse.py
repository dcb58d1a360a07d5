"""The scenario's sled pulse: built once from the scenario, checked for its sign, and described from its
actual values (so a CSV pulse is summarised and titled by what the file holds, not by the half-sine keys).

Sign convention (the plant's, plant.Pulse): the pulse is the sled's deceleration, positive when the sled
slows down, which loads the occupant forwards (+x). A pulse file whose largest negative value exceeds its
largest positive one, or whose velocity change is not positive, is taken as a sign error and rejected.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

STANDARD_GRAVITY = 9.80665  # m/s^2 per G (CGPM 1901 conventional value), as plant.pulse uses it


class PulseError(ValueError):
    """A pulse file is unreadable or has the wrong sign; the message names the file and what is wrong."""


def read_csv_pulse(path: Path, t_start: float = 0.0):  # noqa: ANN201 - plant.Pulse
    """The pulse of a CSV file, checked: readable, and positive = decelerating."""
    from plant import Pulse
    try:
        pulse = Pulse.from_csv(path, t_start=t_start)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise PulseError(f"pulse file {path}: {exc}") from None
    values = np.asarray(pulse.values, dtype=float)
    if not np.all(np.isfinite(values)):
        raise PulseError(f"pulse file {path}: the deceleration column holds a non-finite value")
    peak, trough, dv = float(values.max()), float(values.min()), pulse.delta_v()
    if peak <= 0.0 or -trough > peak or dv <= 0.0:
        raise PulseError(
            f"pulse file {path}: the deceleration looks negative (largest {peak / STANDARD_GRAVITY:.3g} G, "
            f"smallest {trough / STANDARD_GRAVITY:.3g} G, delta-V {dv * 3.6:.3g} km/h). Positive means the sled "
            f"decelerates and the occupant moves forward: flip the sign of the second column")
    return pulse


def make_pulse(scenario: Any):  # noqa: ANN201, ANN001 - cosim.Scenario -> plant.Pulse
    """The plant's pulse for a scenario (kind half_sine, csv or none)."""
    from plant import Pulse
    if scenario.pulse_kind == "csv":
        return read_csv_pulse(scenario.pulse_csv, t_start=scenario.pulse_start)
    if scenario.pulse_kind == "none":
        return Pulse.none()
    return Pulse.half_sine(peak_g=scenario.peak_g, delta_v_kmh=scenario.delta_v_kmh, t_start=scenario.pulse_start)


def describe_pulse(pulse: Any, source: Path | None = None) -> dict[str, Any]:  # noqa: ANN001 - plant.Pulse
    """What the occupant is exposed to: kind, start, end, peak (G, and its time), delta-V (km/h)."""
    if pulse.kind == "half_sine":
        peak, peak_time = pulse.peak, pulse.t_start + 0.5 * pulse.duration
    elif pulse.kind == "table":
        values = np.asarray(pulse.values, dtype=float)
        k = int(np.argmax(values))
        peak, peak_time = float(values[k]), float(pulse.times[k])
    else:
        peak, peak_time = 0.0, pulse.t_start
    out: dict[str, Any] = {"kind": {"table": "csv"}.get(pulse.kind, pulse.kind)}
    if source is not None:
        out["csv"] = str(source)
    out.update(start_s=float(pulse.t_start), end_s=float(pulse.t_end), peak_g=round(peak / STANDARD_GRAVITY, 6),
               peak_time_s=round(float(peak_time), 6), delta_v_kmh=round(pulse.delta_v() * 3.6, 6))
    return out


def pulse_title(description: dict[str, Any]) -> str:
    """A figure title fragment from `describe_pulse`: '5 G half-sine, \u0394V 9.7 km/h'."""
    if description["kind"] == "none":
        return "no pulse"
    name = "half-sine" if description["kind"] == "half_sine" else Path(description.get("csv", "CSV")).name
    return f"{description['peak_g']:.3g} G {name}, \u0394V {description['delta_v_kmh']:.3g} km/h"
