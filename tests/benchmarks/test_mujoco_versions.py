"""benchmarks/perf/mujoco_versions.py: the side-by-side table of two MuJoCo releases' label figures and speed."""

from graspfactory.benchmarks.perf.mujoco_versions import table


def test_table_puts_releases_side_by_side_with_speed_ratios_to_the_first():
    a = {"mujoco": "3.17.0", "load": (1.0, 1.1), "trials_per_s": 20.0, "scene_s_mean": 2.0, "per_point": 0.086}
    b = {"mujoco": "4.2.0", "load": (0.9, 1.0), "trials_per_s": 30.0, "scene_s_mean": 1.0, "per_point": 0.09}
    t = table([a, b]).splitlines()
    assert t[0] == "| figure | MuJoCo 3.17.0 | MuJoCo 4.2.0 |"
    row = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]] for ln in t[2:]}
    assert row["trials/s (hold-testing trial)"] == ["20.0", "30.0 (1.50x)"]  # faster: ratio > 1
    assert row["s per labelled scene (mean)"] == ["2.00", "1.00 (2.00x)"]  # half the time: 2x
    assert row["positive per point"] == ["0.086", "0.090"]  # label figures carry no ratio
    assert row["held given collision-free"] == ["-", "-"]  # missing figures print as '-'
