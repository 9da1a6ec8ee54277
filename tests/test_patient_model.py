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
        m.with_p((math.radians(-175), 0.1))
    with pytest.raises(ValueError, match=r"p\.knee_left_lower: must be between -180 and 180 deg"):
        m.with_p((-3.5, 0.1))


def test_scaled_variation():
    m = thesis_patient()
    s = m.scaled(mass=0.8, length=1.2)
    assert math.isclose(s.thigh_left.mass, 0.8 * 10.48)
    assert math.isclose(s.shank_left.length, 1.2 * 0.434)
    assert math.isclose(s.upper_body.inertia, 0.2176 * 0.8 * 1.44)
    with pytest.raises(ValueError, match="mass_kg"):
        replace(m, thigh_left=Segment(mass=-1, com=(0, -0.17), inertia=0.1, length=0.4))


def test_registry_declares_every_number_of_the_json_form_once():
    """Every number of the JSON form is one registry entry (its field, its range); θ holds the
    ones that enter the graph, and the pydantic schema is generated from them."""
    from solver.model.parameters import REGISTRY, THETA
    from solver.model.patient_json import PatientJSON

    def numbers(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from numbers(v, f"{prefix}{k}.")
            elif isinstance(v, list) and k == "com_m":
                yield from (f"{prefix}{k}[{i}]" for i in range(len(v)))
            elif isinstance(v, float):
                yield f"{prefix}{k}"

    fields = sorted(numbers(thesis_patient().to_dict()))
    assert fields == sorted(p.field for p in REGISTRY)
    assert len({p.name for p in REGISTRY}) == len(REGISTRY)
    m = thesis_patient()
    assert m.theta().tolist() == [m.value(p.name) for p in THETA]
    schema = PatientJSON.model_json_schema()
    thigh = schema["$defs"]["Segment_thigh_left"]["properties"]["mass_kg"]
    assert thigh["minimum"] > 0 and "left thigh" in thigh["description"]


@pytest.mark.parametrize("value", [True, "10.48", None])
def test_numbers_are_strict(value):
    _bad(lambda d: d["segments"]["thigh_left"].update(mass_kg=value), r"segments\.thigh_left\.mass_kg")


def test_value_outside_registry_range_names_field_and_range():
    _bad(lambda d: d["segments"]["shank_left"].update(length_m=2.0), r"segments\.shank_left\.length_m.*0\.7")
    _bad(lambda d: d["joints"]["hip_right"].update(tau_max_Nm=5000), r"joints\.hip_right\.tau_max_Nm")


def test_any_registry_parameter_can_be_an_intervention_parameter():
    m = thesis_patient().with_parameters(("knee_left_tau_max", "thigh_right_length"))
    assert m.p() == (100.0, 0.422)
    moved = m.with_p((60.0, 0.40))
    assert moved.knee_left.tau_max == 60.0 and moved.thigh_right.length == 0.40
    from solver.model.parameters import index

    assert moved.theta()[index("knee_left_tau_max")] == 60.0
    assert m.theta_for((60.0, 0.40))[index("thigh_right_length")] == 0.40
    with pytest.raises(ValueError, match=r"p\.thigh_right_length: must be between"):
        m.with_p((60.0, 1.5))
    with pytest.raises(ValueError, match="choose from"):
        thesis_patient().with_parameters(("ankle_left_lower",))


def test_a_model_stored_before_the_registry_still_loads():
    """Stored patients carry upper_body.length_m = 0.0 from the old schema: accepted, unused."""
    d = thesis_patient().to_dict()
    d["segments"]["upper_body"]["length_m"] = 0.0
    assert PatientModel.from_dict(d) == thesis_patient()


def test_constants_that_do_not_act_do_not_count_between_patients():
    """The thesis hips have no passive forces: their bounds change nothing in the NLP, so they
    add no homotopy steps between two patients; a segment length does."""
    from solver.homotopy.between_patients import acting, theta_distance

    a = thesis_patient()
    b = a.with_values({"hip_left_lower": -1.5, "hip_left_upper": 1.5})
    mask = acting((False, True, False, True))
    assert theta_distance(a.theta(), b.theta(), mask) == 0.0
    c = a.with_values({"thigh_left_length": 0.382})
    assert theta_distance(a.theta(), c.theta(), mask) == pytest.approx(2.0)
    assert theta_distance(a.theta(), a.theta()[:-1], mask) == float("inf")


def test_peak_knee_torque_uses_the_strength_the_gait_was_solved_with():
    from solver.bilevel.assessment import assessment_for
    from solver.ocp.solution import GaitSolution, PhaseTrajectory

    m = thesis_patient()
    ph = PhaseTrajectory(t=[0.0, 0.1], x=[[0.0] * 14] * 2, u=[[0.0, 0.5, 0.0, 0.0]] * 2,
                         ground_reaction=[[0.0, 1.0]] * 2, passive=[[0.0] * 4] * 2, stance="right")
    sol = GaitSolution(status="success", reason="", p=[80.0], parameters=["knee_left_tau_max"], bounds=[],
                       objective=0.0, T1=0.1, T2=0.2, effort=0.0, iterations=0, wall_s=0.0,
                       max_constraint_violation=0.0, phases=[ph, ph], x_end_plus=[0.0] * 14, n_intervals=1,
                       theta=list(m.with_values({"knee_left_tau_max": 80.0}).theta()))
    assert assessment_for(m, "peak_knee_torque").value(sol) == pytest.approx(40.0)
