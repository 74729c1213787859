"""The ``surface`` key (spec version 1: ``on``, which YAML 1.1 reads as ``True``): every shipped spec survives a PyYAML
round trip with the same content hash, the old key is read with a deprecation warning, and the hash keeps the
version-1 canonical form."""

import pathlib
import warnings

import pytest
import yaml

from graspfactory.factory.core.errors import Ctx, SpecError
from graspfactory.factory.spec import load_spec
from graspfactory.labelers.spec import parse_labels

SPECS = sorted((pathlib.Path(__file__).resolve().parents[2] / "scene_specs").glob("*.yaml"))


@pytest.mark.parametrize("path", SPECS, ids=[p.name for p in SPECS])
def test_shipped_spec_survives_a_pyyaml_round_trip(path, tmp_path):
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    out = tmp_path / path.name
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the shipped specs use the new name only
        again = load_spec(out)
        shipped = load_spec(path)
    assert again.content_hash() == shipped.content_hash()
    assert again.to_dict() == shipped.to_dict()


@pytest.mark.parametrize("old", ["on", True])
def test_the_old_key_reads_the_same_with_a_deprecation_warning(old):
    new = parse_labels({"grasps": {"sampler": {"type": "grid", "surface": "cloud"}}, "suction": {"surface": "mesh"}},
                       Ctx(file="new.yaml"))
    with pytest.warns(DeprecationWarning) as rec:
        was = parse_labels({"grasps": {"sampler": {"type": "grid", old: "cloud"}}, "suction": {old: "mesh"}},
                           Ctx(file="old.yaml"))
    msgs = sorted(str(w.message) for w in rec)
    assert len(msgs) == 2 and all("write 'surface'" in m for m in msgs)
    assert msgs[0].startswith("old.yaml: grasps.sampler.on:") and msgs[1].startswith("old.yaml: suction.on:")
    assert was == new and was.suction.surface == "mesh" and was.grasps.sampler.surface == "cloud"


def test_both_names_at_once_are_refused():
    with pytest.raises(SpecError, match="both 'surface' and its old name 'on'"):
        parse_labels({"suction": {"on": "mesh", "surface": "cloud"}}, Ctx())


def test_the_hash_form_keeps_the_version_1_name():
    spec = parse_labels({"grasps": {"sampler": {"type": "surface_normal", "surface": "cloud"}},
                         "suction": {"surface": "visible"}}, Ctx())
    d = spec.to_dict()
    assert d["suction"]["surface"] == "visible" and "on" not in d["suction"]
    h = spec.hash_dict()
    assert h["suction"]["on"] == "visible" and "surface" not in h["suction"]
    assert h["grasps"]["sampler"]["on"] == "cloud" and "surface" not in h["grasps"]["sampler"]
