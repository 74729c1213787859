"""The labels: and gripper: sections: parsing, defaults, round trips, and errors that name the key."""

import pathlib

import pytest
import yaml

from graspfactory.factory.core.errors import Ctx, SpecError
from graspfactory.labelers.gripper import PRESETS, GripperSpec, preset
from graspfactory.labelers.spec import LabelsSpec, gripper_to_dict, parse_gripper, parse_labels

ISSUE_EXAMPLE = """
grasps:
  sampler: {type: surface_normal, points: 120, yaws: 6}
  collision: true
  force_closure: {mu: [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}
  physics: {lift: 0.1, shake: true}
suction: {points: 1024, cup: {radius: 0.01}}
graspness: true
"""


def test_issue_example_parses_and_round_trips():
    spec = parse_labels(yaml.safe_load(ISSUE_EXAMPLE), Ctx(file="s.yaml"))
    assert spec.grasps.sampler.type == "surface_normal" and spec.grasps.sampler.points == 120
    assert spec.grasps.sampler.yaws == 6 and spec.grasps.collision is not None
    assert spec.grasps.force_closure.mu == (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
    assert spec.grasps.physics.lift == 0.1 and spec.grasps.physics.shake is True
    assert spec.suction.points == 1024 and spec.suction.cup.radius == 0.01
    assert spec.graspness is not None
    d = spec.to_dict()
    assert parse_labels(d, Ctx()) == spec
    assert LabelsSpec.from_dict(yaml.safe_load(yaml.safe_dump(d))) == spec


def test_disabled_parts_and_other_samplers():
    spec = parse_labels({"grasps": {"sampler": {"type": "grid", "views": 12, "angles": 4, "depths": [0.01, 0.02]},
                                    "physics": False, "collision": {"approach": 0.03}},
                         "suction": False, "graspness": False}, Ctx())
    assert spec.grasps.sampler.views == 12 and spec.grasps.physics is None and spec.grasps.collision.approach == 0.03
    assert spec.suction is None and spec.graspness is None
    assert parse_labels(spec.to_dict(), Ctx()) == spec
    a = parse_labels({"grasps": {"sampler": {"type": "antipodal", "pairs": 50, "mu": 0.3, "surface": "cloud"}}}, Ctx())
    assert a.grasps.sampler.pairs == 50 and a.grasps.sampler.surface == "cloud"
    assert parse_labels(a.to_dict(), Ctx()) == a


@pytest.mark.parametrize("node, path, allowed", [
    ({"grasp": {}}, "grasp", "graspness"),
    ({"grasps": {"sampler": {"type": "grid", "yaws": 3}}}, "grasps.sampler.yaws", "angles"),
    ({"grasps": {"sampler": {"type": "magic"}}}, "grasps.sampler.type", "surface_normal"),
    ({"grasps": {"force_closure": {"mu": [0.4, 0.2]}}}, "grasps.force_closure.mu", "increasing"),
    ({"suction": {"cup": {"radius": -1}}}, "suction.cup.radius", "(0.0"),
    ({"graspness": 3}, "graspness", "true, false"),
])
def test_errors_name_the_key_and_what_is_allowed(node, path, allowed):
    with pytest.raises(SpecError) as e:
        parse_labels(node, Ctx(file="specs/x.yaml"))
    msg = str(e.value)
    assert msg.startswith("specs/x.yaml") and path in msg and allowed in msg


def test_gripper_presets_files_and_inline(tmp_path: pathlib.Path):
    f = parse_gripper("franka", Ctx(), tmp_path)
    assert f.max_opening == 0.08 and f.finger_length == 0.05 and f is PRESETS["franka"]
    assert parse_gripper("robotiq_2f85", Ctx(), tmp_path).max_opening == 0.085
    (tmp_path / "g.yaml").write_text("preset: franka\nmax_opening: 0.1\nname: wide\n")
    g = parse_gripper("g.yaml", Ctx(), tmp_path)
    assert g.max_opening == 0.1 and g.name == "wide" and g.finger_length == 0.05
    inline = {"max_opening": 0.05, "finger_length": 0.03, "finger_width": 0.01, "finger_thickness": 0.005,
              "palm": {"length": 0.07, "width": 0.02, "thickness": 0.02}}
    h = parse_gripper(inline, Ctx(), tmp_path)
    assert isinstance(h, GripperSpec) and h.base_offset == pytest.approx(0.05)
    assert gripper_to_dict(f) == "franka"
    assert parse_gripper(gripper_to_dict(g), Ctx(), tmp_path) == g
    for bad, text in [("nope", "robotiq_2f85"), ("missing.yaml", "not found"), ({"preset": "franka", "fingers": 3},
                                                                                  "unknown key 'fingers'")]:
        with pytest.raises(SpecError, match=text):
            parse_gripper(bad, Ctx(file="s.yaml"), tmp_path)


def test_gripper_boxes_follow_the_grasp_frame(franka):
    boxes = {n: (h, c) for n, h, c in franka.boxes(0.05)}
    # pads (inner finger faces) at x = ±width/2, fingertips at z = +tip_offset, palm behind the fingers
    assert boxes["finger_right"][1][0] - boxes["finger_right"][0][0] == pytest.approx(0.025)
    assert boxes["finger_left"][1][0] + boxes["finger_left"][0][0] == pytest.approx(-0.025)
    assert boxes["finger_left"][1][2] + boxes["finger_left"][0][2] == pytest.approx(franka.tip_offset, abs=1e-4)
    # Franka's palm (its collision mesh hand.obj) reaches 0.066 m up the hand link, 3.8 mm past VGN's TCP (the palm
    # face of finger_length); a boxes gripper's palm face is exactly there
    assert boxes["palm"][1][2] + boxes["palm"][0][2] == pytest.approx(0.066 - franka.base_offset, abs=2e-4)
    assert boxes["palm"][1][2] + boxes["palm"][0][2] > franka.palm_face_z
    gn = {n: (h, c) for n, h, c in preset("graspnet").boxes(0.05)}
    assert gn["palm"][1][2] + gn["palm"][0][2] == pytest.approx(preset("graspnet").palm_face_z)
