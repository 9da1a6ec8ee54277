import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from solver.model.patient import PatientModel, Segment
from solver.problems.gait7 import thesis_patient

EXAMPLE = Path(__file__).parent.parent / "examples" / "crouch_patient.json"


def test_example_file_is_the_thesis_patient():
    assert PatientModel.load(EXAMPLE) == thesis_patient()
    m = thesis_patient()
    assert [round(math.degrees(v), 9) for v in m.p()] == [20.0, 20.0]
    assert math.isclose(m.knee_left.upper, 2 * math.pi / 3)


def test_json_round_trip():
    m = thesis_patient().scaled(mass=1.2, length=0.8)
    assert PatientModel.from_dict(json.loads(json.dumps(m.to_dict()))) == m


def _bad(mutate, field):
    d = thesis_patient().to_dict()
    mutate(d)
    with pytest.raises(ValueError, match=field):
        PatientModel.from_dict(d)


def test_non_positive_mass_names_field():
    _bad(lambda d: d["segments"]["thigh_left"].update(mass_kg=0), r"thigh_left\.mass_kg")
    _bad(lambda d: d["segments"]["upper_body"].update(mass_kg=-3), r"upper_body\.mass_kg")


def test_nan_names_field():
    _bad(lambda d: d["segments"]["shank_right"].update(inertia_kgm2=float("nan")), r"shank_right\.inertia_kgm2")
    _bad(lambda d: d["joints"]["knee_left"].update(damping=float("inf")), r"knee_left\.damping")


def test_inverted_bound_names_field():
    _bad(lambda d: d["joints"]["knee_right"].update(lower_deg=130), r"knee_right\.lower_deg")


def test_missing_field_and_unknown_parameter():
    _bad(lambda d: d["segments"].pop("shank_left"), r"segments\.shank_left")
    _bad(lambda d: d.update(parameters=["ankle_left_lower"]), "parameters")
    _bad(lambda d: d.update(parameters=["hip_left_lower"]), "passive")


def test_p_outside_bounds_names_parameter():
    m = thesis_patient()
    with pytest.raises(ValueError, match=r"p\.knee_left_lower"):
        m.with_p((math.radians(125), 0.1))
    with pytest.raises(ValueError, match=r"p\.knee_right_lower"):
        m.with_p((0.1, float("nan")))
    with pytest.raises(ValueError, match="expected 2 values"):
        m.with_p((0.1,))
    with pytest.raises(ValueError, match="physical range"):
        m.with_p((-3.5, 0.1))


def test_scaled_variation():
    m = thesis_patient()
    s = m.scaled(mass=0.8, length=1.2)
    assert math.isclose(s.thigh_left.mass, 0.8 * 10.48)
    assert math.isclose(s.shank_left.length, 1.2 * 0.434)
    assert math.isclose(s.upper_body.inertia, 0.2176 * 0.8 * 1.44)
    with pytest.raises(ValueError, match="mass_kg"):
        replace(m, thigh_left=Segment(mass=-1, com=(0, -0.17), inertia=0.1, length=0.4))
