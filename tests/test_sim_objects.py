"""The object library: the documented attributes, lookups, layouts, and clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.errors import MeshError, ModelFolderError, SimError
from sim.objects import MODELS_ENV_VAR, ObjectLibrary
from sim.ycbv import POSECNN_SYMMETRIC_IDS, YCBV_NAMES


def test_standins_have_the_documented_attributes(standin_library):
    assert len(standin_library) == 10
    for obj in standin_library:
        assert obj.name.startswith("standin_") and obj.is_standin
        assert obj.name.removeprefix("standin_") == YCBV_NAMES[obj.obj_id - 1]
        assert obj.points.shape == (1500, 3) and obj.points.dtype == np.float64
        assert 0.05 < obj.diameter < 0.35
        assert obj.symmetric == (obj.obj_id in POSECNN_SYMMETRIC_IDS)
        assert obj.mass > 0
        # points lie on the surface: inside the bounding box, none further than the diameter
        lo, hi = obj.mesh.bounds
        assert np.all(obj.points >= lo - 1e-9) and np.all(obj.points <= hi + 1e-9)


def test_model_points_are_the_same_on_every_load(standin_library):
    again = ObjectLibrary.standins()
    for a, b in zip(standin_library, again):
        assert np.array_equal(a.points, b.points)


def test_surface_points_cover_the_surface_at_their_spacing(standin_library):
    """The collision scene's geometry: no gap on a face much wider than the spacing (the 1,500
    model points leave ~9 mm gaps on a cracker box), on the surface, the same on every load."""
    from scipy.spatial import cKDTree

    box = standin_library.by_id(2)  # the cracker box stand-in, the largest faces
    for spacing in (0.003, 0.005):
        pts = box.surface_points(spacing)
        assert pts is box.surface_points(spacing)  # memoised
        probe, _ = __import__("trimesh").sample.sample_surface(box.mesh, 20000, seed=7)
        gap = cKDTree(pts).query(probe)[0]
        assert np.percentile(gap, 99) < 1.5 * spacing
        if spacing == 0.003:  # much denser than the model points
            assert np.percentile(cKDTree(box.points).query(probe)[0], 99) > 2 * np.percentile(gap, 99)
        lo, hi = box.mesh.bounds
        assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
    assert np.array_equal(ObjectLibrary.standins().by_id(2).surface_points(0.003), box.surface_points(0.003))


def test_lookup_by_id_and_by_name(standin_library):
    obj = standin_library.by_id(21)
    assert standin_library.by_name(obj.name) is obj
    assert standin_library[21] is obj and standin_library[obj.name] is obj
    assert 21 in standin_library and obj.name in standin_library
    assert [o.obj_id for o in standin_library] == sorted(standin_library.obj_ids)
    with pytest.raises(KeyError, match="available"):
        standin_library.by_id(11)


def test_from_env_without_the_variable_gives_the_standins(monkeypatch):
    monkeypatch.delenv(MODELS_ENV_VAR, raising=False)
    lib = ObjectLibrary.from_env()
    assert all(o.is_standin for o in lib)


def test_bop_symmetry_option_widens_the_set(standin_library):
    lib = ObjectLibrary.standins(symmetry="bop")
    assert lib.by_id(1).symmetric and not standin_library.by_id(1).symmetric


@pytest.mark.parametrize("make,match", [
    (lambda p: p / "nope", "does not exist"),
    (lambda p: p, "is empty"),
])
def test_missing_or_empty_folder_is_a_clear_error(tmp_path, make, match):
    with pytest.raises(ModelFolderError, match=match):
        ObjectLibrary.load(make(tmp_path))


def test_folder_without_a_known_layout_names_the_folder(tmp_path):
    (tmp_path / "readme.txt").write_text("hi")
    with pytest.raises(ModelFolderError, match=str(tmp_path)):
        ObjectLibrary.load(tmp_path)


def test_malformed_manifest_names_the_file(tmp_path):
    (tmp_path / "manifest.json").write_text('{"objects": [')
    with pytest.raises(ModelFolderError, match=r"manifest\.json is not valid JSON"):
        ObjectLibrary.load(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"objects": [{"name": "x"}]}))
    with pytest.raises(ModelFolderError, match=r"manifest\.json: objects\[0\]"):
        ObjectLibrary.load(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"objects": [{"name": "024_bowl", "bop_obj_id": 13, "files": {"mesh": "024_bowl/textured.obj"}}]}))
    with pytest.raises(MeshError, match=r"024_bowl/textured\.obj"):
        ObjectLibrary.load(tmp_path)


def test_malformed_models_info_and_mesh_name_the_file(tmp_path):
    (tmp_path / "models_info.json").write_text(json.dumps({"1": {"size_x": 3}}))
    with pytest.raises(ModelFolderError, match=r"models_info\.json: entry '1'.*diameter"):
        ObjectLibrary.load(tmp_path)
    (tmp_path / "models_info.json").write_text(json.dumps({"1": {"diameter": 100.0}}))
    with pytest.raises(MeshError, match=r"obj_000001\.ply does not exist"):
        ObjectLibrary.load(tmp_path)
    (tmp_path / "obj_000001.ply").write_text("ply\ngarbage\n")
    with pytest.raises(MeshError, match=r"obj_000001\.ply"):
        ObjectLibrary.load(tmp_path)


def test_unknown_ycbv_folder_name_is_an_error(tmp_path, standin_library):
    (tmp_path / "999_thing").mkdir()
    standin_library.by_id(1).mesh.export(tmp_path / "999_thing" / "textured.obj")
    with pytest.raises(ModelFolderError, match="999_thing"):
        ObjectLibrary.load(tmp_path)


def test_every_error_is_a_sim_error():
    assert issubclass(ModelFolderError, SimError) and issubclass(MeshError, SimError)


@pytest.mark.ycb
def test_the_real_library_has_21_objects_in_bop_order(ycb_library):
    assert ycb_library.obj_ids == list(range(1, 22))
    assert ycb_library.names == list(YCBV_NAMES)
    assert {o.obj_id for o in ycb_library if o.symmetric} == {13, 16, 19, 20, 21}
    for obj in ycb_library:
        assert obj.points.shape == (1500, 3)
        assert obj.texture_path is not None and obj.texture_path.is_file()
        # manifest diameters agree with the mesh's own vertex diameter (to 0.5 mm)
        from sim.object_model import mesh_diameter

        assert obj.diameter == pytest.approx(mesh_diameter(obj.mesh), abs=5e-4)


@pytest.mark.ycb
def test_ycbv_layout_without_manifest_loads_the_same_objects(ycb_library, tmp_path):
    import os

    root = os.environ["T6D_MODELS_DIR"]
    for name in ("024_bowl", "061_foam_brick"):
        (tmp_path / name).symlink_to(os.path.join(root, name))
    lib = ObjectLibrary.load(tmp_path)
    assert lib.obj_ids == [13, 21]
    for obj in lib:
        ref = ycb_library.by_id(obj.obj_id)
        assert np.array_equal(obj.points, ref.points)
        assert obj.diameter == pytest.approx(ref.diameter, abs=5e-4)


def test_sim_imports_no_torch():
    import subprocess
    import sys

    code = ("import sys, sim.objects, sim.collision, sim.scene, sim.render, sim.bop, sim.generate, "
            "cli.generate; sys.exit('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0, "sim/ must not import torch"
