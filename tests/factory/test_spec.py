"""Scene spec: loading, validation errors (file:line, key path, value, allowed), round trips, hashes, overrides."""

from __future__ import annotations

import copy
import math
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from graspfactory.factory.spec import (
    ArcPlacement,
    CapPlacement,
    Constant,
    LookAtPlacement,
    MeshDirSource,
    PackedLayout,
    PileLayout,
    Poisson,
    SceneSpec,
    SpecError,
    Uniform,
    load_spec,
)
from graspfactory.factory.spec.loader import apply_overrides, load_yaml_with_lines

REPO = pathlib.Path(__file__).resolve().parents[2]
SPECS = sorted((REPO / "scene_specs").glob("*.yaml"))

FIXED = {
    "version": 1, "name": "fixed", "seed": 7, "scenes": 4, "shard_size": 2,
    "objects": {"sources": [{"type": "primitives", "shapes": ["box", "sphere"], "count": 5, "seed": 3}],
                "count": {"poisson": 2, "offset": 1}, "size": {"uniform": [0.04, 0.08]},
                "decomposition": {"method": "convex_hull"}},
    "layout": {"type": "packed"},
    "camera": {"views": {"choice": [1, 2], "weights": [1, 3]}, "noise": {"type": "structured_light"}},
}
#: sha256 of the canonical JSON of SceneSpec.from_dict(FIXED).to_dict(). If this changes, the canonical form
#: (or a default) changed: datasets written before will refuse to mix with new runs — bump it knowingly.
FIXED_HASH = "ec78c5929d1091ae60dd07eabebd366513464ec59e9af290ec8e2c6c823cb7c6"  # issue 12: scenes, asset_root out


def minimal() -> dict:
    return {"version": 1, "name": "t", "objects": {"sources": [{"type": "primitives", "count": 3}]}}


def write(tmp_path: pathlib.Path, text: str, name: str = "spec.yaml") -> pathlib.Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# ------------------------------------------------------------------------------------------ shipped specs


def test_shipped_specs_exist():
    names = {p.stem for p in SPECS}
    assert {"quickstart", "vgn-pile", "vgn-packed", "graspnet-tabletop", "single-object"} <= names


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.stem)
def test_shipped_spec_loads_and_round_trips(path):
    spec = load_spec(path)
    assert spec.source_file == str(path)
    again = SceneSpec.from_dict(spec.to_dict())
    assert again == spec
    assert again.to_dict() == spec.to_dict()
    assert again.content_hash() == spec.content_hash()
    assert spec.gripper is not None and spec.labels is not None  # every shipped spec labels its scenes


def test_vgn_recipe():
    pile, packed = load_spec(REPO / "scene_specs/vgn-pile.yaml"), load_spec(REPO / "scene_specs/vgn-packed.yaml")
    for s in (pile, packed):
        assert s.workspace.size == (0.3, 0.3, 0.3)
        assert s.tsdf.resolution == 40 and math.isclose(s.voxel_size, 0.0075)
        assert s.objects.count == Poisson(4.0, 1)
        assert s.camera.views == Uniform(1, 6, integer=True)
        assert (s.camera.width, s.camera.height, s.camera.fx, s.camera.fy) == (640, 480, 540.0, 540.0)
        assert isinstance(s.camera.placement, CapPlacement)
        assert s.camera.placement.radius == Uniform(0.48, 0.72)
        assert s.objects.sources[0].type == "pybullet" and s.objects.sources[0].set == "random_urdfs"
        assert 0.08 <= s.objects.size.mean <= 0.1
    assert isinstance(pile.layout, PileLayout) and isinstance(packed.layout, PackedLayout)
    assert packed.layout.max_attempts == 12


def test_quickstart_is_tiny():
    q = load_spec(REPO / "scene_specs/quickstart.yaml")
    assert q.scenes <= 4 and q.camera.views == Constant(2, integer=True)
    assert q.objects.decomposition.method == "convex_hull"
    assert all(s.type == "primitives" for s in q.objects.sources)


def test_tabletop_and_single():
    t = load_spec(REPO / "scene_specs/graspnet-tabletop.yaml")
    assert t.workspace.table_size[0] > 0.6 and t.objects.count.low == 8 and t.objects.count.high == 12
    assert isinstance(t.camera.placement, ArcPlacement)
    s = load_spec(REPO / "scene_specs/single-object.yaml")
    assert s.layout.type == "single" and s.layout.stable_pose and s.objects.count == Constant(1, integer=True)


# ------------------------------------------------------------------------------------------ defaults, derived


def test_defaults_and_derived_properties():
    s = SceneSpec.from_dict(minimal())
    assert s.seed == 0 and s.layout.type == "pile" and s.camera.renderer == "mujoco"
    np.testing.assert_allclose(s.workspace_min, [0, 0, -0.05])
    np.testing.assert_allclose(s.workspace_max, [0.3, 0.3, 0.25])
    np.testing.assert_allclose(s.workspace.center, [0.15, 0.15, 0.0])
    np.testing.assert_allclose(s.camera.K, [[540, 0, 320], [0, 540, 240], [0, 0, 1]])
    assert math.isclose(s.truncation, 0.03)
    assert s.num_shards == 1
    # dependent defaults follow other sections
    d = minimal()
    d["workspace"] = {"size": [0.5, 0.4, 0.3]}
    d["camera"] = {"width": 100, "height": 80}
    s2 = SceneSpec.from_dict(d)
    assert s2.camera.placement.center == (0.25, 0.2, 0.0)
    assert (s2.camera.cx, s2.camera.cy) == (50.0, 40.0)
    assert math.isclose(s2.tsdf_length, 0.5)


def test_placements_and_layouts_parse():
    d = minimal()
    d["camera"] = {"views": 2, "placement": {"type": "look_at", "eyes": [[0, 0, 0.5], [0.3, 0.3, 0.5]]}}
    d["layout"] = {"type": "single", "stable_pose": False}
    s = SceneSpec.from_dict(d)
    assert isinstance(s.camera.placement, LookAtPlacement) and len(s.camera.placement.eyes) == 2
    assert s.layout.position == (0.15, 0.15) and s.layout.stable_pose is False
    assert SceneSpec.from_dict(s.to_dict()) == s
    d["layout"] = "packed"
    d["camera"]["placement"] = "arc"
    s = SceneSpec.from_dict(d)
    assert s.layout.type == "packed" and s.camera.placement.type == "arc"


# ------------------------------------------------------------------------------------------ hash


def test_hash_matches_literal():
    assert SceneSpec.from_dict(copy.deepcopy(FIXED)).content_hash() == FIXED_HASH


def test_hash_stable_across_processes():
    code = ("import json,sys; from factory.spec import SceneSpec; "
            "print(SceneSpec.from_dict(json.loads(sys.argv[1])).content_hash())")
    import json

    out = subprocess.run([sys.executable, "-c", code, json.dumps(FIXED)], capture_output=True, text=True,
                         check=True, env={"PYTHONHASHSEED": "123", "PATH": "/usr/bin:/bin"})
    assert out.stdout.strip() == FIXED_HASH


def test_hash_changes_with_content_not_with_cache_dir(tmp_path):
    a = SceneSpec.from_dict(copy.deepcopy(FIXED))
    d = copy.deepcopy(FIXED)
    d["seed"] = 8
    assert SceneSpec.from_dict(d).content_hash() != a.content_hash()
    d = copy.deepcopy(FIXED)
    d["objects"]["cache_dir"] = str(tmp_path / "cache")
    b = SceneSpec.from_dict(d)
    assert b.objects.cache_dir == str((tmp_path / "cache").resolve())
    assert b.content_hash() == a.content_hash() and b != a
    c = a.with_overrides(["scenes=40"])  # the scene count is the plan, not the content: a dataset grows
    assert c.content_hash() == a.content_hash() and c != a


def test_equal_specs_written_differently_hash_equal():
    d = copy.deepcopy(FIXED)
    d["camera"]["fx"] = 540  # int vs float default
    d["objects"]["sources"][0]["shapes"] = ["box", "sphere"]
    d["layout"] = "packed"
    assert SceneSpec.from_dict(d).content_hash() == FIXED_HASH


# ------------------------------------------------------------------------------------------ gripper / labels


def test_gripper_and_labels_delegate_to_labelers():
    pytest.importorskip("graspfactory.labelers.spec")
    d = minimal()
    d["gripper"] = "franka"
    d["labels"] = {}
    s = SceneSpec.from_dict(d)
    assert s.gripper is not None and s.labels is not None
    assert SceneSpec.from_dict(s.to_dict()) == s
    d["gripper"] = "no-such-hand"
    with pytest.raises(SpecError, match="gripper"):
        SceneSpec.from_dict(d)


# ------------------------------------------------------------------------------------------ file errors


def test_error_names_file_line_path_value_allowed(tmp_path):
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources:
            - {type: primitives, count: 3}
          count: -3
        """)
    with pytest.raises(SpecError) as e:
        load_spec(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:6: objects.count: got -3")
    assert "allowed:" in msg and e.value.line == 6 and e.value.path == ("objects", "count")
    assert e.value.value == -3


def test_unknown_key_rejected_with_line(tmp_path):
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources: [{type: primitives}]
        camera:
          width: 64
          hieght: 48
        """)
    with pytest.raises(SpecError) as e:
        load_spec(p)
    assert f"{p}:7: camera.hieght: unknown key 'hieght'" in str(e.value)
    assert "height" in e.value.allowed


def test_list_item_line(tmp_path):
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources:
            - {type: primitives}
            - {type: pybullet, ids: "0-2000"}
        """)
    with pytest.raises(SpecError) as e:
        load_spec(p)
    assert e.value.line == 6 and e.value.path == ("objects", "sources", 1, "ids")


def test_yaml_syntax_error_and_duplicates(tmp_path):
    p = write(tmp_path, "version: 1\nname: [t\n")
    with pytest.raises(SpecError, match="invalid YAML"):
        load_spec(p)
    p = write(tmp_path, "version: 1\nname: a\nname: b\nobjects: {sources: [{type: primitives}]}\n")
    with pytest.raises(SpecError) as e:
        load_spec(p)
    assert "duplicate key" in str(e.value) and e.value.line == 3
    with pytest.raises(SpecError, match="not found"):
        load_spec(tmp_path / "missing.yaml")
    with pytest.raises(SpecError, match="empty"):
        load_spec(write(tmp_path, "# nothing\n"))


def test_yaml_is_safe(tmp_path):
    p = write(tmp_path, "version: 1\nname: !!python/object/apply:os.system ['true']\nobjects: {sources: []}\n")
    with pytest.raises(SpecError, match="invalid YAML"):
        load_spec(p)


def test_lines_map():
    data, lines = load_yaml_with_lines("a:\n  b: 1\n  c:\n    - 2\n    - 3\n")
    assert data == {"a": {"b": 1, "c": [2, 3]}}
    assert lines[("a",)] == 1 and lines[("a", "b")] == 2 and lines[("a", "c", 1)] == 5
    data, _ = load_yaml_with_lines("lin_tol: 5e-3\nbig: 1E6\nname: e5\n")
    assert data == {"lin_tol": 0.005, "big": 1e6, "name": "e5"}  # exponent floats without a dot


# ------------------------------------------------------------------------------------------ paths


def test_mesh_dir_relative_to_spec_and_asset_root(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "root" / "m2").mkdir(parents=True)
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources: [{type: mesh_dir, path: meshes}]
        """)
    s = load_spec(p)
    src = s.objects.sources[0]
    assert isinstance(src, MeshDirSource) and src.path == str((tmp_path / "meshes").resolve())
    p = write(tmp_path, """\
        version: 1
        name: t
        asset_root: root
        objects:
          sources: [{type: mesh_dir, path: m2, pattern: "*.stl"}]
        """, "b.yaml")
    s = load_spec(p)
    assert s.asset_root == str((tmp_path / "root").resolve())
    assert s.objects.sources[0].path == str((tmp_path / "root" / "m2").resolve())
    assert s.objects.sources[0].pattern == ("*.stl",)
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources: [{type: mesh_dir, path: nowhere}]
        """, "c.yaml")
    with pytest.raises(SpecError) as e:
        load_spec(p)
    assert "directory not found" in str(e.value) and e.value.line == 4
    # a stored spec re-read elsewhere may skip the existence check
    s = load_spec(p, check_paths=False)
    assert s.objects.sources[0].path.endswith("nowhere")


def test_relative_path_without_file_is_an_error():
    d = minimal()
    d["objects"]["sources"] = [{"type": "mesh_dir", "path": "rel"}]
    with pytest.raises(SpecError, match="relative path"):
        SceneSpec.from_dict(d)


# ------------------------------------------------------------------------------------------ overrides


def test_overrides_applied_before_validation(tmp_path):
    p = write(tmp_path, """\
        version: 1
        name: t
        objects:
          sources: [{type: primitives, count: 3}]
        """)
    s = load_spec(p, ["objects.count={uniform: [1, 3]}", "camera.views=2", "objects.sources.0.count=7",
                      "layout.type=packed", "name=other"])
    assert s.objects.count == Uniform(1, 3, integer=True)
    assert s.camera.views == Constant(2, integer=True)
    assert s.objects.sources[0].count == 7 and s.layout.type == "packed" and s.name == "other"
    with pytest.raises(SpecError) as e:
        load_spec(p, ["camera.views=0"])
    assert "camera.views" in str(e.value) and "got 0" in str(e.value)
    with pytest.raises(SpecError, match="unknown key"):
        load_spec(p, ["camera.colour=1"])
    for bad in ["noequals", "=3", "a..b=1", "objects.sources.5.count=1", "name.x=1", "a=[1"]:
        with pytest.raises(SpecError):
            load_spec(p, [bad])


def test_apply_overrides_does_not_mutate():
    d = {"a": {"b": 1}}
    out = apply_overrides(d, ["a.b=2", "a.c.d=true"])
    assert d == {"a": {"b": 1}} and out == {"a": {"b": 2, "c": {"d": True}}}


# ------------------------------------------------------------------------------------------ malformed table


def _set(d: dict, path: str, value) -> dict:
    d = copy.deepcopy(d)
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = d
    for k in keys[:-1]:
        node = node.setdefault(k, {}) if isinstance(node, dict) else node[k]
    if value is DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


DELETE = object()

MALFORMED = [
    # (key path to set, value, key path expected in the message)
    ("version", 2, "version"),
    ("version", "1", "version"),
    ("version", DELETE, "version"),
    ("name", DELETE, "name"),
    ("name", "", "name"),
    ("name", 3, "name"),
    ("seed", -1, "seed"),
    ("seed", 1.5, "seed"),
    ("seed", True, "seed"),
    ("scenes", 0, "scenes"),
    ("shard_size", "many", "shard_size"),
    ("extra", 1, "extra"),
    ("workspace", [0.3], "workspace"),
    ("workspace.size", [0.3, 0.3], "workspace.size"),
    ("workspace.size", [0.3, 0.3, -0.3], "workspace.size[2]"),
    ("workspace.size", "big", "workspace.size"),
    ("workspace.below_table", 0.5, "workspace.below_table"),
    ("workspace.table_size", [0.6, "x"], "workspace.table_size[1]"),
    ("workspace.height", 1, "workspace.height"),
    ("objects", DELETE, "objects"),
    ("objects", [], "objects"),
    ("objects.sources", [], "objects.sources"),
    ("objects.sources", "primitives", "objects.sources"),
    ("objects.sources.0.type", "ycb", "objects.sources[0].type"),
    ("objects.sources.0.type", DELETE, "objects.sources[0].type"),
    ("objects.sources.0.shapes", ["box", "torus"], "objects.sources[0].shapes[1]"),
    ("objects.sources.0.shapes", ["box", "box"], "objects.sources[0].shapes"),
    ("objects.sources.0.count", 0, "objects.sources[0].count"),
    ("objects.sources.0.set", "lego", "objects.sources[0].set"),
    ("objects.sources.0", {"type": "primitives", "set": "blocks", "shapes": ["box"]}, "objects.sources[0].shapes"),
    ("objects.sources.0.colour", "red", "objects.sources[0].colour"),
    ("objects.sources.0", {"type": "pybullet", "ids": "5-2"}, "objects.sources[0].ids"),
    ("objects.sources.0", {"type": "pybullet", "ids": [1, 1000]}, "objects.sources[0].ids[1]"),
    ("objects.sources.0", {"type": "pybullet", "ids": "a-b"}, "objects.sources[0].ids"),
    ("objects.sources.0", {"type": "pybullet", "set": "household", "names": ["chair"]}, "objects.sources[0].names[0]"),
    ("objects.sources.0", {"type": "pybullet", "set": "household", "ids": "0-3"}, "objects.sources[0].ids"),
    ("objects.sources.0", {"type": "mesh_dir"}, "objects.sources[0].path"),
    ("objects.sources.0", {"type": "mesh_dir", "path": "/nonexistent/meshes"}, "objects.sources[0].path"),
    ("objects.count", 0, "objects.count"),
    ("objects.count", {"poisson": 4}, "objects.count.offset"),
    ("objects.count", {"uniform": [1.5, 3]}, "objects.count.uniform[0]"),
    ("objects.count", {"gamma": 2}, "objects.count"),
    ("objects.size", -0.1, "objects.size"),
    ("objects.size", {"normal": [0.1, 0.01]}, "objects.size.clip"),
    ("objects.density", 0, "objects.density"),
    ("objects.friction", {"choice": [0.5, 1.0], "weights": [1]}, "objects.friction.weights"),
    ("objects.split", "val", "objects.split"),
    ("objects.test_fraction", 1.5, "objects.test_fraction"),
    ("objects.decomposition", {"method": "vhacd"}, "objects.decomposition.method"),
    ("objects.decomposition", {"threshold": 0}, "objects.decomposition.threshold"),
    ("objects.decomposition", {"max_convex_hull": 2.5}, "objects.decomposition.max_convex_hull"),
    ("objects.cache_dir", 5, "objects.cache_dir"),
    ("layout", {"type": "tower"}, "layout.type"),
    ("layout", {"drop_height": 0.2}, "layout.type"),
    ("layout", {"type": "pile", "margin": 0.1}, "layout.margin"),
    ("layout", {"type": "packed", "max_attempts": 0}, "layout.max_attempts"),
    ("layout", {"type": "pile", "settle": {"lin_tol": 0}}, "layout.settle.lin_tol"),
    ("layout", {"type": "pile", "settle": {"min_steps": 10, "max_steps": 5}}, "layout.settle.min_steps"),
    ("layout", {"type": "single", "position": [0.1]}, "layout.position"),
    ("layout", {"type": "single", "stable_pose": "yes"}, "layout.stable_pose"),
    ("camera.width", 0, "camera.width"),
    ("camera.width", 64.5, "camera.width"),
    ("camera.fx", "540", "camera.fx"),
    ("camera.zfar", 0.05, "camera.zfar"),
    ("camera.views", 0, "camera.views"),
    ("camera.views", {"poisson": 3, "offset": 1}, "camera.views.poisson"),
    ("camera.renderer", "blender", "camera.renderer"),
    ("camera.rgb", 1, "camera.rgb"),
    ("camera.placement", {"type": "orbit"}, "camera.placement.type"),
    ("camera.placement", {"type": "cap", "radius": {"uniform": [0.5, 0.4]}}, "camera.placement.radius.uniform"),
    ("camera.placement", {"type": "cap", "theta": 4.0}, "camera.placement.theta"),
    ("camera.placement", {"type": "arc", "phi": 1.0}, "camera.placement.phi"),
    ("camera.placement", {"type": "look_at"}, "camera.placement.eyes"),
    ("camera.placement", {"type": "look_at", "eyes": [[0, 0]]}, "camera.placement.eyes[0]"),
    ("camera.placement", {"type": "look_at", "eyes": [[0, 0, "up"]]}, "camera.placement.eyes[0][2]"),
    ("camera.placement", {"type": "look_at", "eyes": [[0.15, 0.15, 0.0]]}, "camera.placement.eyes[0]"),
    ("camera.noise", {"type": "kinect"}, "camera.noise.type"),
    ("camera.noise", {"type": "none", "dropout": 0.1}, "camera.noise.dropout"),
    ("camera.noise", {"type": "structured_light", "dropout": 2}, "camera.noise.dropout"),
    ("tsdf.resolution", 2, "tsdf.resolution"),
    ("tsdf.truncation_voxels", -1, "tsdf.truncation_voxels"),
    ("tsdf.voxel", 0.01, "tsdf.voxel"),
    ("cloud.max_points", 0, "cloud.max_points"),
    ("cloud.normal_radius", 0, "cloud.normal_radius"),
]


def test_malformed_table_is_large():
    assert len(MALFORMED) >= 50


@pytest.mark.parametrize("path,value,expect", MALFORMED, ids=[f"{i:02d}-{m[0]}" for i, m in enumerate(MALFORMED)])
def test_malformed_spec_gives_clean_error(path, value, expect):
    d = minimal()
    d["camera"] = {"views": 1}
    d = _set(d, path, value)
    with pytest.raises(SpecError) as e:
        SceneSpec.from_dict(d)
    msg = str(e.value)
    assert "\n" not in msg, msg  # one line: the CLI prints it as is
    assert f": {expect}:" in msg or f": {expect}." in msg or f": {expect}[" in msg, msg
    assert "allowed:" in msg, msg


def test_fuzzed_specs_never_raise_other_errors(tmp_path):
    """Random spec trees and random YAML texts: either a spec or a one-line SpecError, never another exception."""
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    leaf = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(-2, 2), st.just(float("nan")),
                     st.text(max_size=4), st.sampled_from(["pile", "cap", "primitives", "0-3", "box"]))
    keys = st.sampled_from(["version", "name", "objects", "sources", "type", "count", "camera", "views",
                            "layout", "uniform", "poisson", "placement", "size", "tsdf", "x"])
    tree = st.recursive(leaf, lambda ch: st.one_of(st.lists(ch, max_size=3), st.dictionaries(keys, ch, max_size=4)),
                        max_leaves=12)
    del hypothesis

    @settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.dictionaries(keys, tree, max_size=6))
    def run(d):
        base = minimal()
        base.update(d)
        try:
            SceneSpec.from_dict(base)
        except SpecError as e:
            assert "\n" not in str(e)

    run()

    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
    @given(st.text(alphabet="version:1 name:objects\n-{}[],'\"&*!|>#%@`", max_size=60))
    def run_text(text):
        p = tmp_path / "fuzz.yaml"
        p.write_text(text)
        try:
            load_spec(p)
        except SpecError as e:
            assert "\n" not in str(e)

    run_text()


# ------------------------------------------------------------------------------------------ docs


def _keys(node, out):
    if isinstance(node, dict):
        for k, v in node.items():
            out.add(k)
            _keys(v, out)
    elif isinstance(node, list):
        for v in node:
            _keys(v, out)
    return out


def test_docs_cover_every_key_and_example_parses(tmp_path):
    pytest.importorskip("graspfactory.labelers.spec")
    text = (REPO / "docs" / "SPECS.md").read_text()
    example = text.split("## Example", 1)[1].split("```yaml", 1)[1].split("```", 1)[0]
    p = write(tmp_path, example)
    s = load_spec(p, check_paths=False)
    assert s.name == "my-pile" and s.gripper is not None
    keys = set()
    for f in SPECS:
        _keys(load_spec(f).to_dict(), keys)
    for extra in ({"type": "look_at", "eyes": [[0, 0, 1]]}, {"type": "arc"}):
        d = minimal()
        d["camera"] = {"views": 1, "placement": extra}
        _keys(SceneSpec.from_dict(d).to_dict(), keys)
    for lay in ("pile", "packed", "single"):
        d = minimal()
        d["layout"] = lay
        _keys(SceneSpec.from_dict(d).to_dict(), keys)
    d = minimal()
    d["objects"]["sources"].append({"type": "mesh_dir", "path": str(tmp_path)})
    _keys(SceneSpec.from_dict(d).to_dict(), keys)
    keys -= {"gripper", "labels"}
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, f"docs/SPECS.md does not document: {missing}"


def test_with_overrides():
    s = SceneSpec.from_dict(minimal())
    t = s.with_overrides(["scenes=3", "camera.views={uniform: [1, 2]}"])
    assert t.scenes == 3 and t.camera.views == Uniform(1, 2, integer=True) and t.name == s.name
    assert s.scenes == 10
    with pytest.raises(SpecError, match="scenes"):
        s.with_overrides(["scenes=-1"])


def test_round_trip_every_section(tmp_path):
    d = minimal()
    d["objects"]["sources"] = [
        {"type": "primitives", "set": "blocks", "count": 4},
        {"type": "primitives", "shapes": "sphere"},
        {"type": "pybullet", "ids": [3, 1, 2, 9]},
        {"type": "pybullet", "set": "household", "names": ["bunny", "teddy"]},
        {"type": "mesh_dir", "path": str(tmp_path), "pattern": "*.ply", "scale": 0.01, "recursive": True},
    ]
    d["objects"].update(size={"normal": [0.09, 0.01], "clip": [0.05, 0.12]}, scale={"choice": [0.9, 1.1]},
                        cache_dir=str(tmp_path / "c"), decomposition={"method": "coacd", "max_convex_hull": 4})
    d["layout"] = {"type": "pile", "box_size": None, "settle": {"max_steps": 100, "min_steps": 10}}
    d["camera"] = {"views": {"choice": [1, 2]}, "noise": {"type": "structured_light", "dropout": 0.1},
                   "placement": {"type": "arc", "radius": 0.5, "phi_end": 2.0}, "rgb": True}
    d["cloud"] = {"max_points": None}
    s = SceneSpec.from_dict(d)
    assert s.objects.sources[2].ids == (1, 2, 3, 9) and s.objects.sources[2].to_dict()["ids"] == "1-3,9"
    assert s.layout.box_size is None and s.cloud.max_points is None
    assert SceneSpec.from_dict(s.to_dict()) == s
    assert SceneSpec.from_dict(s.to_dict()).to_json() == s.to_json()


@pytest.mark.parametrize("path,value,registry", [
    ("layout", {"type": "tower"}, "layout"),
    ("camera.placement", {"type": "orbit"}, "placement"),
    ("camera.noise", {"type": "kinect"}, "noise"),
    ("camera.renderer", "blender", "renderer"),
    ("objects.sources.0", {"type": "shapenet"}, "source"),
    ("objects.decomposition", {"method": "vhacd"}, "decomposition"),
])
def test_type_errors_list_the_registered_names(path, value, registry):
    """``type:`` values are checked against the registry that dispatches them; the error lists its names."""
    from graspfactory.factory.assets import DECOMPOSITIONS, SOURCES
    from graspfactory.factory.camera import PLACEMENTS
    from graspfactory.factory.render import NOISE_MODELS, RENDERERS
    from graspfactory.factory.scene import LAYOUTS

    reg = {"layout": LAYOUTS, "placement": PLACEMENTS, "noise": NOISE_MODELS, "renderer": RENDERERS,
           "source": SOURCES, "decomposition": DECOMPOSITIONS}[registry]
    d = minimal()
    d["camera"] = {"views": 1}
    d = _set(d, path, value)
    with pytest.raises(SpecError) as e:
        SceneSpec.from_dict(d)
    assert "allowed: " + ", ".join(reg.names()) in str(e.value)


def test_registries_hold_the_shipped_variants():
    from graspfactory.factory.assets import DECOMPOSITIONS, SOURCES
    from graspfactory.factory.camera import PLACEMENTS
    from graspfactory.factory.render import NOISE_MODELS, RENDERERS
    from graspfactory.factory.scene import LAYOUTS

    assert LAYOUTS.names() == ["packed", "pile", "single"]
    assert PLACEMENTS.names() == ["arc", "cap", "look_at"]
    assert NOISE_MODELS.names() == ["none", "structured_light"]
    assert RENDERERS.names() == ["mujoco", "open3d"]
    assert SOURCES.names() == ["mesh_dir", "primitives", "pybullet"]
    assert DECOMPOSITIONS.names() == ["coacd", "convex_hull"]
    for name in LAYOUTS:
        assert LAYOUTS.get(name).spec.type == name
    for name in PLACEMENTS:
        assert PLACEMENTS.get(name).spec.type == name
    for name in SOURCES:
        assert SOURCES.get(name).spec.type == name


def test_shipped_specs_hash_as_before():
    """Pinned hashes of the shipped specs (issue 12: ``scenes`` and ``asset_root`` left out, paths by content;
    issue 11: the hold-testing trial, pair-friction analytic labels and cloud sampling change every grasp recipe,
    then the 2.5 ms trial timestep; issue 28: ACRONYM's free-floating trial on single-object; issue 24: VGN's trial rules, finger torsion and pybullet's contact margin on the vgn-* specs; issue 23: GraspNet's force-closure rule on
    graspnet-tabletop);
    a change here means datasets made before it are refused as "another spec"."""
    want = {
        "graspnet-tabletop.yaml": "aad232024461622b1c3bd33be524679b868a2428d31d4d1b18e7db49ec998c25",
        "quickstart.yaml": "b34ee062e0d3118ca0db09d73b89b7edc0fd9341ac4fa795d0dad4f3f4c8602d",
        "single-object.yaml": "dd6cb785b1fb31ac528fc2f7cfd5b56a76ec77867c3e300d4f5fa86002fc4196",
        "vgn-packed.yaml": "ea998fe8db469fcca6aad10793265d8130865febb42999dd50b6fa49dfad1b8a",
        "vgn-pile.yaml": "edc1495bcd71c6b5b0d3674afb958b04ff0925bc04003f60135bd3f35de89034",
    }
    root = pathlib.Path(__file__).resolve().parents[2] / "scene_specs"
    got = {name: load_spec(root / name, check_paths=False).content_hash() for name in want}
    assert got == want

