"""The built model against gait2392 itself (OpenSim's own numbers), skipped without ../shared."""

from __future__ import annotations

import pytest

from synergysim.protocol import gravity_moment, isometric_knee_torque

ANGLES = (0.0, 20.0, 60.0, 90.0)
TESTED = ("RF", "VL", "VM", "ST", "BF", "MG")
QUADRICEPS = ("RF", "VL", "VM")
HAMSTRINGS = ("ST", "BF")


def _group_torque(model, angle, group):
    result = isometric_knee_torque(model, angle, {m: 1.0 for m in group}, include_gravity=False)
    return sum(e.torque_nm for e in result.muscles if e.muscle in group)


def test_gait2392_is_matched_to_the_canonical_muscles(gait2392_model):
    assert gait2392_model.muscles == ("RF", "VL", "VM", "ST", "BF", "MG", "TA")
    assert gait2392_model.muscle_names["RF"] == "rect_fem_r" and gait2392_model.muscle_names["BF"] == "bifemlh_r"
    # gait2392's knee_angle_r runs -120..10 deg: negative in flexion, detected from the range
    assert gait2392_model.flexion_sign == -1
    assert gait2392_model.angle_range_deg == pytest.approx((-10.0, 120.0), abs=1e-5)


def test_parameter_table_holds_gait2392_numbers(knee_model, gait2392_model):
    built = knee_model.osim_model.getMuscles()
    reference = gait2392_model.osim_model.getMuscles()
    for muscle, name in knee_model.muscle_names.items():
        a, b = built.get(name), reference.get(name)
        assert a.getMaxIsometricForce() == pytest.approx(b.getMaxIsometricForce(), rel=1e-9), muscle
        assert a.getOptimalFiberLength() == pytest.approx(b.getOptimalFiberLength(), rel=1e-9), muscle
        assert a.getTendonSlackLength() == pytest.approx(b.getTendonSlackLength(), rel=1e-9), muscle
        assert a.getPennationAngleAtOptimalFiberLength() == pytest.approx(
            b.getPennationAngleAtOptimalFiberLength(), abs=1e-9), muscle


@pytest.mark.parametrize("angle", ANGLES)
def test_moment_arms_within_3_mm_of_gait2392(knee_model, gait2392_model, angle):
    ours = isometric_knee_torque(knee_model, angle, {}, include_gravity=False)
    theirs = isometric_knee_torque(gait2392_model, angle, {}, include_gravity=False)
    for muscle in TESTED:
        assert ours.muscle(muscle).moment_arm_m == pytest.approx(theirs.muscle(muscle).moment_arm_m, abs=3e-3), muscle
        # in fact the same geometry: sub-micrometre agreement
        assert abs(ours.muscle(muscle).moment_arm_m - theirs.muscle(muscle).moment_arm_m) < 1e-6


@pytest.mark.parametrize("angle", ANGLES)
def test_max_quadriceps_and_hamstring_torques_within_10_percent_of_gait2392(knee_model, gait2392_model, angle):
    for group in (QUADRICEPS, HAMSTRINGS):
        ours = _group_torque(knee_model, angle, group)
        theirs = _group_torque(gait2392_model, angle, group)
        assert ours == pytest.approx(theirs, rel=0.10), group
        assert ours == pytest.approx(theirs, rel=1e-6), group


@pytest.mark.parametrize("angle", (0.0, 45.0, 90.0))
def test_gravity_moment_matches_gait2392_supine(knee_model, gait2392_model, angle):
    # same shank and foot masses; gait2392 posed supine by turning gravity posterior
    assert gravity_moment(knee_model, angle) == pytest.approx(gravity_moment(gait2392_model, angle), rel=1e-6)


def test_pin_knee_departs_from_gait2392_which_is_why_it_is_not_the_default(knee_model, gait2392_model):
    """The paper's plain pin knee misses gait2392's rolling-knee moment arms by more than 3 mm
    (the tibia translations add to the moment arm), so the default knee is gait2392's."""
    from synergysim.model import build_knee_model

    pin = build_knee_model(knee_joint="pin")
    assert knee_model.osim_model.getJointSet().get("knee_r").getConcreteClassName() == "CustomJoint"
    ours = isometric_knee_torque(pin, 60.0, {}, include_gravity=False)
    theirs = isometric_knee_torque(gait2392_model, 60.0, {}, include_gravity=False)
    differences = [abs(ours.muscle(m).moment_arm_m - theirs.muscle(m).moment_arm_m) for m in TESTED]
    assert max(differences) > 3e-3
    # still a knee: quadriceps extend, hamstrings flex
    assert ours.muscle("VL").moment_arm_m > 0.02 and ours.muscle("ST").moment_arm_m < -0.02
