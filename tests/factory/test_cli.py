"""The graspfactory CLI: --help teaches, bad input gives one line and exit 2, inspect --json keys, validate."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from graspfactory.factory.cli import build_parser, main
from graspfactory.factory.store import create_dataset, spec_dict_hash
from graspfactory.factory.testing.store import box_library, synthetic_record

ROOT = pathlib.Path(__file__).resolve().parents[2]
QUICK = ROOT / "scene_specs" / "quickstart.yaml"


@pytest.fixture()
def dataset(tmp_path):
    lib = box_library(2)
    url = str(tmp_path / "c.zarr")
    spec = {"name": "cli", "seed": 0, "scenes": 3, "shard_size": 2}
    h = spec_dict_hash(spec)
    rng = np.random.default_rng(0)
    w = create_dataset(url, spec=spec, provenance={"git_revision": "abc"}, library=lib)
    from graspfactory.factory.core.payloads import FailureRecord
    w.write_shard(0, [synthetic_record(rng, 0, h, lib, views=2)], [FailureRecord(1, "scene", "SceneBuildError: x", 0)])
    w.write_shard(1, [synthetic_record(rng, 2, h, lib, views=2)])
    return url


def test_help_teaches(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for s in ("generate", "inspect", "validate", "examples:", "--workers 8", "--address auto", "--png", "--json"):
        assert s in out
    with pytest.raises(SystemExit):
        main(["generate", "--help"])
    out = capsys.readouterr().out
    for s in ("--out", "--scenes", "--workers", "--address", "--overwrite", "--set"):
        assert s in out


def test_entry_point_and_python_m_factory(tmp_path):
    r = subprocess.run([sys.executable, "-m", "graspfactory.factory", "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "graspfactory" in r.stdout
    exe = pathlib.Path(sys.executable).parent / "graspfactory"
    if exe.exists():
        r = subprocess.run([str(exe), "validate", str(tmp_path / "none")], capture_output=True, text=True, timeout=120)
        assert r.returncode == 1 and "does not exist" in r.stdout


@pytest.mark.parametrize("argv, needle", [
    (["generate", "MISSING.yaml", "--out", "X"], "spec file not found"),
    (["generate", str(QUICK), "--out", "X", "--set", "camera.views=-1"], "camera.views"),
    (["generate", str(QUICK), "--out", "X", "--set", "nonsense_key=1"], "nonsense_key"),
    (["generate", str(QUICK), "--out", "X", "--scenes", "0"], "--scenes"),
    (["generate", str(QUICK), "--out", "X", "--workers", "0"], "--workers"),
    (["inspect", "NOT_A_DATASET"], "does not exist"),
    (["bogus"], "invalid choice"),
    (["generate", str(QUICK)], "--out"),
])
def test_bad_input_one_line_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        rc = main(argv)
        raise SystemExit(rc)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, err


def test_bad_spec_subprocess_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: x\nseed: -4\nobjects: {sources: []}\n")
    r = subprocess.run([sys.executable, "-m", "graspfactory.factory", "generate", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "bad.yaml" in lines[0], r.stderr


def test_inspect_json_keys(dataset, capsys):
    assert main(["inspect", dataset, "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["scenes"] == 2 and s["failures"] == 1 and s["failures_by_stage"] == {"scene": 1}
    assert set(s["rows"]) == {"scenes", "views", "objects", "cloud", "view_clouds", "grasps", "suction", "point_labels"}
    assert s["rows"]["views"] == 4
    for k in ("spec_hash", "bytes", "time_per_stage_s", "objects", "rejected_objects", "provenance", "shards"):
        assert k in s
    assert main(["inspect", dataset]) == 0
    out = capsys.readouterr().out
    assert "failures: 1" in out and "scene 1 [scene] SceneBuildError" in out


def test_inspect_scene_and_png(dataset, tmp_path, capsys):
    png = tmp_path / "s.png"
    assert main(["inspect", dataset, "--scene", "2", "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "wrote" in capsys.readouterr().out
    assert main(["inspect", dataset, "--scene", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["index"] == 2
    assert main(["inspect", dataset, "--scene", "1"]) == 2
    assert "failed in scene" in capsys.readouterr().err


def test_validate_exit_codes(dataset, capsys):
    assert main(["validate", dataset]) == 0
    assert "OK" in capsys.readouterr().out
    p = next(pathlib.Path(dataset, "shards", "shard-000001", "tsdf", "tsdf").glob("c*"))
    p.write_bytes(b"garbage")
    assert main(["validate", dataset]) == 1
    out = capsys.readouterr().out
    assert "shard-000001" in out


def test_plugin_subcommands_register_when_present():
    sub = {a.dest: a for a in build_parser()._actions}["command"]
    assert {"generate", "inspect", "validate"} <= set(sub.choices)


def test_debug_after_the_subcommand_and_worker_traceback(tmp_path, capsys, monkeypatch):
    """``--debug`` is accepted after the sub-command; a failure inside a worker carries the worker's traceback,
    and --debug prints it (without --debug: one line that says to rerun with it)."""
    from graspfactory.factory import cli
    from graspfactory.factory.cli import _split_debug
    from graspfactory.factory.executors import TaskError

    assert _split_debug(["generate", "s.yaml", "--debug"]) == (["generate", "s.yaml"], True)
    assert _split_debug(["--debug", "inspect", "x"]) == (["inspect", "x"], True)
    assert _split_debug(["inspect", "x", "--", "--debug"]) == (["inspect", "x", "--", "--debug"], False)

    def failing(args):
        raise TaskError("shard 0: FileNotFoundError: The specified key does not exist.",
                        traceback='Traceback (most recent call last):\n  File "writer.py", line 1, in write_shard\n'
                                  'FileNotFoundError: The specified key does not exist.\n')

    monkeypatch.setattr(cli, "_cmd_validate", failing)
    assert cli.main(["validate", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "rerun with --debug" in err and "in write_shard" not in err
    with pytest.raises(TaskError):
        cli.main(["validate", str(tmp_path), "--debug"])
    err = capsys.readouterr().err
    assert "worker traceback" in err and 'File "writer.py", line 1, in write_shard' in err


def _gf(*argv: str, tmp_path: pathlib.Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.run([sys.executable, "-m", "graspfactory.factory", *argv], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path, env=env)


def _assert_quiet_exit(stderr: str) -> None:
    """Nothing a user reads as a crash: no traceback, no 'Exception ignored' from a GL context's __del__."""
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr


@pytest.mark.sim
def test_generate_exits_0_and_quietly_when_every_scene_is_written(tmp_path):
    r = _gf("generate", str(QUICK), "--out", str(tmp_path / "q.zarr"), "--scenes", "1", "--quiet", tmp_path=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "wrote 1 scenes" in r.stdout and "failures: 0" in r.stdout
    _assert_quiet_exit(r.stderr)


@pytest.mark.sim
def test_generate_exits_1_when_scenes_fail_and_says_how_many_and_why(tmp_path):
    """A settle budget of one step fails every scene at the scene stage: exit 1, 'N of M scenes failed', the stage
    and the first reason on stderr; the failures are recorded in the dataset (inspect lists them)."""
    out = tmp_path / "f.zarr"
    r = _gf("generate", str(QUICK), "--out", str(out), "--scenes", "2", "--quiet", "--set", "layout.settle.max_steps=1",
            "--set", "layout.settle.min_steps=0", "--set", "layout.max_attempts=1", tmp_path=tmp_path)
    assert r.returncode == 1, (r.stdout, r.stderr)
    assert "2 of 2 scenes failed" in r.stderr and "'scene': 2" in r.stderr and "did not settle" in r.stderr
    assert "wrote 0 scenes" in r.stdout
    _assert_quiet_exit(r.stderr)
    s = _gf("inspect", str(out), "--json", tmp_path=tmp_path)
    assert json.loads(s.stdout)["failures"] == 2
