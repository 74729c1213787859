"""The cross-simulator check: VGN's trial in pybullet agrees with ours where the answer is known."""

import numpy as np
import pytest

from graspfactory.factory.core.frames import matrix_to_quat
from graspfactory.factory.core.payloads import GraspOutcome, GraspTable, LabelSet
from graspfactory.factory.testing.labelers import TOP_DOWN, box_asset, make_record, make_state, resting
from graspfactory.labelers.gripper import preset
from graspfactory.labelers.physics import GraspSimulator
from graspfactory.labelers.spec import PhysicsSpec

pytest.importorskip("pybullet")
from graspfactory.benchmarks.perf.crosscheck import PybulletTrials, cohen_kappa, crosscheck, format_report  # noqa: E402

pytestmark = pytest.mark.sim
TOP = 0.06
VGN_RULES = PhysicsSpec(approach_clearance=0.0025, retreat="vgn", success_rule="contact")


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def box():
    b = box_asset((0.04, 0.10, 0.06), friction=1.0)
    return make_state([(b, resting(b, 0.15, 0.15))])


@pytest.fixture(scope="module")
def cases():
    g = preset("franka")
    return {  # (grasp centre, R, expected success)
        "across the 4 cm side": (np.array([0.15, 0.15, TOP - 0.02]), TOP_DOWN, True),
        "along the 10 cm side": (np.array([0.15, 0.15, TOP - 0.02]), TOP_DOWN @ _rz(np.pi / 2), False),
        "tips 5 mm above the top": (np.array([0.15, 0.15, TOP + 0.005 + g.tip_offset]), TOP_DOWN, False),
    }


def test_known_grasps_agree_in_both_simulators(box, cases):
    g = preset("franka")
    pb = PybulletTrials(box, g)
    try:
        got = {k: pb.trial(p, R) for k, (p, R, _) in cases.items()}
    finally:
        pb.close()
    mj = {k: GraspSimulator(box, g, VGN_RULES).trial(p, R, 0)[0] for k, (p, R, _) in cases.items()}
    for k, (_, _, ok) in cases.items():
        assert got[k][0] == ok, (k, got[k])
        assert (GraspOutcome(mj[k]) == GraspOutcome.SUCCESS) == ok, (k, GraspOutcome(mj[k]))
    assert got["along the 10 cm side"][1] == "approach_contact"  # collides in both
    assert GraspOutcome(mj["along the 10 cm side"]) == GraspOutcome.COLLIDES_ON_APPROACH
    assert got["tips 5 mm above the top"][1] == "no_contact"
    assert GraspOutcome(mj["tips 5 mm above the top"]) == GraspOutcome.NO_CONTACT
    assert got["across the 4 cm side"][2] == pytest.approx(0.04, abs=4e-3)  # pybullet pads its hulls ~1.5 mm a side


def test_crosscheck_of_stored_rows(box, cases):
    g = preset("franka")
    pos = np.array([c[0] for c in cases.values()])
    R = np.array([c[1] for c in cases.values()])
    out = GraspSimulator(box, g, VGN_RULES).run(pos, R, np.zeros(len(pos), int)).outcome
    n = len(pos)
    G = GraspTable(position=pos, quat_xyzw=matrix_to_quat(R), width=np.full(n, 0.08), object_index=np.zeros(n, np.int16),
                   collision=np.zeros(n, bool), min_mu=np.zeros(n, np.float32), physics=out.astype(np.uint8),
                   sampler=np.zeros(n, np.uint8), contacts=np.full((n, 2, 3), np.nan), success=out == GraspOutcome.SUCCESS)
    rec = make_record(box, cloud_points=200)
    import dataclasses

    rec = dataclasses.replace(rec, labels=LabelSet(grasps=G))
    res = crosscheck([rec], g, VGN_RULES, noise=True, progress=False)
    assert res["rows"] == 3 and res["agreement"] == 1.0 and res["kappa"] == pytest.approx(1.0)
    assert res["confusion"] == {"both_success": 1, "mujoco_only": 0, "vgn_only": 0, "both_fail": 2}
    assert res["vgn_reasons"]["approach_contact"] == 1 and res["vgn_reasons"]["no_contact"] == 1
    assert res["noise_floor_mujoco"] == 1.0 and res["noise_floor_vgn"] == 1.0
    text = format_report(res)
    assert "Cohen's kappa 1.000" in text and "| MuJoCo success | 1 | 0 |" in text


def test_cohen_kappa():
    a = np.array([1, 1, 0, 0, 1, 0], bool)
    assert cohen_kappa(a, a) == 1.0
    assert cohen_kappa(a, ~a) == pytest.approx(-1.0)
    b = np.array([1, 0, 0, 0, 1, 1], bool)  # po = 4/6, pe = 0.5
    assert cohen_kappa(a, b) == pytest.approx((4 / 6 - 0.5) / 0.5)


def test_clearance_probe_matches_vgn_at_the_shipped_clearance():
    from graspfactory.benchmarks.perf.crosscheck import clearance_probe

    rows = {r["gap_mm"]: r for r in clearance_probe(preset("franka"), gaps_mm=(1.5, 3.0), clearances=(0.0, 0.0025))}
    # 1.5 mm short of the top: pybullet reports a contact (VGN stops), MuJoCo only with the 2.5 mm clearance
    assert rows[1.5]["vgn_stops"] and rows[1.5]["ours_2.5mm_stops"] and not rows[1.5]["ours_0mm_stops"]
    assert not rows[3.0]["vgn_stops"] and not rows[3.0]["ours_2.5mm_stops"]
