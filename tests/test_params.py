"""Parameter validation: every bad value names the field, the value and the range."""

import dataclasses
import math

import pytest

from robofish_mj import params
from robofish_mj.params import DEFAULT, FishParams


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"geometry__link_lengths": (0.044, -0.043, 0.04, 0.01, 0.063)}, "geometry.link_lengths[1]"),
        ({"geometry__link_lengths": (0.044, 0.043)}, "geometry.link_lengths"),
        ({"geometry__fin_thickness": float("nan")}, "geometry.fin_thickness"),
        ({"masses__density_ratio": 0.0}, "masses.density_ratio"),
        ({"fluid__density": -1000.0}, "fluid.density"),
        ({"fluid__inflow": "sideways"}, "fluid.inflow"),
        ({"fluid__hull_forces": "native"}, "fluid.hull_forces"),
        ({"fin__span": float("inf")}, "fin.span"),
        ({"servo__kp": 0.0}, "servo.kp"),
        ({"servo__drive": "hydraulic"}, "servo.drive"),
        ({"ballast__stroke_x": 0.5}, "ballast.stroke_x"),
        ({"gait__frequency": -2.857}, "gait.frequency"),
        ({"gait__amplitudes_deg": (3, 8, "x")}, "gait.amplitudes_deg[2]"),
        ({"timestep": 0.0}, "timestep"),
        ({"timestep": 0.002}, "timestep (with integrator implicitfast)"),
        ({"integrator": "Euler", "timestep": 0.002}, "timestep (with integrator Euler)"),
        ({"integrator": "leapfrog"}, "integrator"),
    ],
)
def test_invalid_values_name_field_value_and_range(kw, field):
    with pytest.raises(ValueError) as exc:
        DEFAULT.replace(**kw)
    msg = str(exc.value)
    assert msg.startswith(field)
    assert "got" in msg or "one of" in msg or "must have" in msg


def test_range_is_in_the_message():
    with pytest.raises(ValueError, match=r"gait.frequency must be in \(0, 10\] Hz, got -1"):
        params.Gait(frequency=-1)


@pytest.mark.parametrize("value", [0, -3, True, 1.0, 2.5, "3", None])
def test_check_int_refuses_what_is_not_an_integer_in_range(value):
    with pytest.raises(ValueError, match=r"^record_every must be an integer >= 1, got "):
        params.check_int("record_every", value, 1)


def test_check_int_takes_python_and_numpy_integers():
    import numpy as np

    assert params.check_int("n", 3, 1) == 3 and params.check_int("n", np.int64(1), 1) == 1
    assert type(params.check_int("n", np.int32(7), 0)) is int


def test_unknown_fields_are_rejected():
    with pytest.raises(ValueError, match="unknown parameter gait.speed"):
        DEFAULT.replace(gait__speed=1.0)
    with pytest.raises(ValueError, match="unknown parameter section"):
        DEFAULT.replace(wings__span=1.0)


def test_frozen_and_defaults_from_spec():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT.gait.frequency = 3.0
    assert DEFAULT.gait.frequency == 2.857
    assert DEFAULT.geometry.body_length == pytest.approx(0.200)
    assert DEFAULT.fin.added_mass == pytest.approx(math.pi * 1000 * 0.06 * 0.025**2)
    assert isinstance(DEFAULT, FishParams)


def test_inconsistent_mass_layout_is_rejected():
    from robofish_mj import model

    with pytest.raises(ValueError, match="ballast"):
        model.derive(DEFAULT.replace(masses__ballast_mass_x=0.02, masses__ballast_mass_y=0.02))


@pytest.mark.slow
def test_default_timestep_agrees_with_a_quarter_millisecond():
    """The default step against dt = 0.25 ms, same integrator: open-loop forward speed (6 s from rest)
    and P2's closed-loop 3-D RMSE (first 10 s) within 2 %, the criterion the default is held to
    (docs/decisions.md, "Time step and integrator"). Measured over these 10 s: 1 ms +1.2 % (speed
    +0.05 %), 2.5 ms +4.3 %; 5 ms -1.5 % here but +3.9 % over the whole path, which
    benchmarks/default_timestep.py measures with Table 1."""
    from robofish_mj import experiments, openloop

    fine = DEFAULT.replace(timestep=0.00025)

    def speed(p):
        run = openloop.simulate_batch(p, duration=6.0, nthread=1, record_every=max(1, round(0.005 / p.timestep)))
        return run[0].summary["surge_speed_mps"]

    def p2_rmse(p):  # recorded every 10 ms at either step (record_every counts steps)
        return experiments.run_track("p2", duration=10.0, params=p, record_every=round(0.01 / p.timestep)).rmse_3d_m

    assert speed(DEFAULT) == pytest.approx(speed(fine), rel=0.02)
    assert p2_rmse(DEFAULT) == pytest.approx(p2_rmse(fine), rel=0.02)
