"""Sweep and tuning configurations: bad ones are rejected before anything runs, with the key named."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.studies.configs import ConfigError
from cosim.studies.sweep import load_sweep
from cosim.studies.tune import load_tuning

SCENARIO = """name = "short"
[time]
start = -0.2
end = -0.1
"""


def _test_csv(folder: Path, header: str = "head.forward_excursion [mm]") -> None:
    t = np.linspace(-0.2, -0.1, 101)
    pd.DataFrame({"time [s]": t, header: np.sin(t)}).to_csv(folder / "test.csv", index=False)


def _tune_toml(folder: Path, parameter: str = 'name = "posture.kp.trunk_neck"\nbounds = [1.0, 64.0]',
               curve: str = 'test = "test.csv"\nchannel = "head.forward_excursion"') -> Path:
    (folder / "short.toml").write_text(SCENARIO)
    _test_csv(folder)
    path = folder / "tune.toml"
    path.write_text(f"""[tune]
evaluations = 4
[[tune.parameter]]
{parameter}
scale = "log"
[[tune.parameter]]
name = "force.kp.feet"
bounds = [0.0005, 0.01]
[[tune.scenario]]
file = "short.toml"
[[tune.scenario.curve]]
{curve}
""")
    return path


def test_a_good_tuning_configuration_loads(tmp_path: Path) -> None:
    config = load_tuning(_tune_toml(tmp_path))
    trunk, feet = config.parameters
    assert len(trunk.members) == 6 and all(m.startswith("posture.kp.") for m in trunk.members)
    assert trunk.start == 8.0 and trunk.log       # the FMU's (paper's) value
    assert feet.members == ("force.kp.foot_r", "force.kp.foot_l")
    curve = config.scenarios[0].curves[0]
    np.testing.assert_allclose(curve.values, np.sin(curve.time) * 1e-3)   # mm -> m


@pytest.mark.parametrize("parameter, message", [
    ('name = "posture.kp.tail"\nbounds = [1.0, 64.0]', r"tune\.parameter\[0\]\.name.*posture\.kp\.tail"),
    ('name = "posture.kp.trunk_neck"\nbounds = [64.0, 1.0]', r"tune\.parameter\[0\]\.bounds.*reversed"),
    ('name = "posture.kp.trunk_neck"\nbounds = [0.0, 64.0]', r"tune\.parameter\[0\]\.bounds.*log scale"),
    ('name = "posture.kp.trunk_neck"\nbounds = [1.0, 4.0]', r"tune\.parameter\[0\]\.start.*outside"),
    ('name = "posture.kp.trunk_neck"\nbounds = [1.0, 64.0]\nstep = 3', r"tune\.parameter\[0\]\.step"),
])
def test_bad_parameters_are_rejected(tmp_path: Path, parameter: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_tuning(_tune_toml(tmp_path, parameter=parameter))


@pytest.mark.parametrize("curve, message", [
    ('test = "test.csv"\nchannel = "head.forward_excursion"\ncolumn = "head_x"',
     r"tune\.scenario\[0\]\.curve\[0\]\.column.*no column 'head_x'"),
    ('test = "test.csv"\nchannel = "force.foot_r"\ncolumn = "head.forward_excursion"',
     r"tune\.scenario\[0\]\.curve\[0\]\.units.*'mm' \(length\) does not match.*'N' \(force\)"),
    ('test = "test.csv"\nchannel = "head.forward_excursion"\nunits = "m"', r"curve\[0\]\.units.*contradicts"),
    ('test = "missing.csv"\nchannel = "head.forward_excursion"', r"curve\[0\]\.test.*not found"),
    ('test = "test.csv"\nchannel = "head.sideways"', r"curve\[0\]\.channel.*head\.sideways"),
    ('test = "test.csv"\nchannel = "head.forward_excursion"\nwindow = [0.2, 0.1]', r"curve\[0\]\.window.*reversed"),
])
def test_bad_curves_are_rejected(tmp_path: Path, curve: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_tuning(_tune_toml(tmp_path, curve=curve))


def test_a_csv_column_without_units_needs_them_stated(tmp_path: Path) -> None:
    path = _tune_toml(tmp_path)
    _test_csv(tmp_path, header="head.forward_excursion")
    with pytest.raises(ConfigError, match=r"curve\[0\]\.units.*state the units"):
        load_tuning(path)


@pytest.mark.parametrize("channel, header, factor", [
    ("region.t1.forward_excursion", "t1 [cm]", 1e-2),           # a plant column (cosim.core.units)
    ("angle.neck.flexion_extension", "neck [deg]", np.pi / 180),  # the plant's angles, in rad
    ("force.foot_r", "pedal [kN]", 1e3),                        # an FMU input: its model description's unit
    ("posture.u.neck.rotation", "u [1]", 1.0),                  # an FMU output, dimensionless
])
def test_a_channel_has_the_unit_its_time_series_column_is_stored_with(tmp_path: Path, channel: str, header: str,
                                                                     factor: float) -> None:
    from cosim.core.units import column_unit
    path = _tune_toml(tmp_path, curve=f'test = "test.csv"\nchannel = "{channel}"\ncolumn = "{header.split()[0]}"')
    _test_csv(tmp_path, header=header)
    curve = load_tuning(path).scenarios[0].curves[0]
    np.testing.assert_allclose(curve.values, np.sin(curve.time) * factor)
    from cosim.core.parameters import read_description
    from cosim.core.scenario import DEFAULT_FMU
    variables = {v.name: v for v in read_description(DEFAULT_FMU).modelVariables}
    assert column_unit(channel, variables) in ("m", "rad", "N", "1")


def _sweep_toml(folder: Path, body: str) -> Path:
    (folder / "short.toml").write_text(SCENARIO)
    path = folder / "sweep.toml"
    path.write_text('[sweep]\nscenario = "short.toml"\n' + body)
    return path


@pytest.mark.parametrize("body, message", [
    ('[sweep.keys]\n"pulse.peak" = [1.0, 2.0]\n', r"sweep\.keys\.pulse\.peak.*no scenario key"),
    ('[sweep.keys]\n"fmu.parameters.posture.kp.tail" = [1.0]\n', r"sweep\.keys\.fmu\.parameters\.posture\.kp\.tail"),
    ('[sweep.keys]\n"plant.stiffness" = [1.0]\n', r"sweep\.keys\.plant\.stiffness.*no plant option"),
    ('method = "lhs"\nsamples = 4\n[sweep.keys]\n"pulse.peak_g" = [5.0, 2.5]\n',
     r"sweep\.keys\.pulse\.peak_g.*reversed"),
    ('method = "list"\n[sweep.keys]\n"pulse.peak_g" = [2.0, 3.0]\n"pulse.start" = [0.0]\n', r"equal length"),
    ('responses = ["head_peak"]\n[sweep.keys]\n"pulse.peak_g" = [2.0]\n', r"sweep\.responses.*head_peak"),
    ('[sweep.keys]\n"pulse.peak_g" = [2.0, -1.0]\n', r"pulse\.peak_g.*must be a finite number > 0"),
    ('method = "random"\n[sweep.keys]\n"pulse.peak_g" = [2.0]\n', r"sweep\.method"),
])
def test_bad_sweeps_are_rejected(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_sweep(_sweep_toml(tmp_path, body))


def test_sweep_points(tmp_path: Path) -> None:
    grid = load_sweep(_sweep_toml(tmp_path, '[sweep.keys]\n"pulse.peak_g" = [2.0, 3.0]\n"condition" = '
                                            '["relaxed", "braced", "cadaver"]\n'))
    assert len(grid.points) == 6
    lhs = load_sweep(_sweep_toml(tmp_path, 'method = "lhs"\nsamples = 10\n[sweep.keys]\n'
                                           '"pulse.peak_g" = [2.0, 6.0]\n'
                                           '"fmu.parameters.posture.kp.legs" = { bounds = [0.5, 8.0], '
                                           'scale = "log" }\n'))
    g = np.array([p["pulse.peak_g"] for p in lhs.points])
    kp = np.array([p["fmu.parameters.posture.kp.legs"] for p in lhs.points])
    assert len(g) == 10 and g.min() >= 2.0 and g.max() <= 6.0
    # a Latin hypercube: one sample in each of the 10 strata of every key (log strata for the log key)
    assert sorted(np.floor((g - 2.0) / 0.4).astype(int)) == list(range(10))
    assert sorted(np.floor(np.log(kp / 0.5) / (np.log(16.0) / 10)).astype(int)) == list(range(10))
    scenario = lhs.base.scenario(lhs.points[0])
    assert scenario.fmu_parameters["posture.kp.knee_r.flexion_extension"] == kp[0]
