"""``benchmarks/perf/acronym_agreement.py`` on an ACRONYM folder made in code (a 100 × 60 × 40 mm box, three grasps
with known answers; see ``formats_fixtures.acronym_grasps_mesh_frame``), judged by the shipped single-object recipe
(ACRONYM's protocol, true-mesh collision)."""

from __future__ import annotations

import json

from formats_fixtures import write_acronym_fixture

from graspfactory.benchmarks.perf.acronym_agreement import main


def test_agreement_script_on_a_box(tmp_path, capsys):
    write_acronym_fixture(tmp_path / "acr")
    out = tmp_path / "agree.json"
    assert main([str(tmp_path / "acr"), "--parts", "hull", "--grasps", "0", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    box = res["objects"][0]
    assert box["object"] == "Box" and box["grasps"] == 3
    # grasp 1 closes along the 100 mm side: its pads start inside the box, a collision ACRONYM's label calls held
    assert box["disagreements"].get("theirs held / ours collision (FCL)") == 1
    assert abs(box["colliding_ours"] - 1 / 3) < 1e-9
    assert sum(v["grasps"] for v in box["by_lever_arm"].values()) == 3
    assert "agreement" in capsys.readouterr().out
