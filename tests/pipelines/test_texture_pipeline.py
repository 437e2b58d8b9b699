"""``meshwright texture`` end to end: synthetic photos of known albedo (seed 002's set-up), the
DLT path from control points, the real textured spot re-textured from rendered photos, the
Middlebury temple from its 16 real photos, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from meshwright.core.observations import ControlPoints, Observations
from meshwright.io import load, save
from meshwright.io._images import encode_png, read_texture
from meshwright.io.cameras import write_cameras
from meshwright.io.observations import write_control_points, write_observations
from tests.cli.runner import run
from tests.texture.truth import psnr, seed_setup


def write_photos(folder: Path, images: list[np.ndarray], names: list[str]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, image in zip(names, images, strict=True):
        p = folder / f"{name}.png"
        p.write_bytes(encode_png(image))
        paths.append(p)
    return paths


@pytest.fixture(scope="module")
def seed_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Seed 002's set-up as files: the face mesh (no colours), five photos, true cameras,
    control points and their observations; and the true vertex albedo."""
    folder = tmp_path_factory.mktemp("seed002")
    _, mesh, ps = seed_setup()
    truth = np.asarray(mesh.vertex_colors, dtype=np.float64)
    bare = mesh.replace(vertex_colors=None, vertex_attributes={}, unit="m")
    save(bare, folder / "face.ply")
    names = [c.name for c in ps.cameras]
    photos = write_photos(folder / "photos", list(ps.images), names)
    write_cameras(list(ps.cameras), folder / "cams.json", unit="m")
    obs = Observations.from_arrays(
        ps.observations_true + np.random.default_rng(0).normal(0, 0.3, ps.observations.shape),
        camera_names=names,
        point_names=list(ps.control_names),
    )
    write_observations(obs, folder / "obs.csv")
    write_control_points(
        ControlPoints(tuple(ps.control_names), ps.control_points, unit="m"), folder / "cp.csv"
    )
    return {"folder": folder, "photos": photos, "truth": truth, "mesh": bare, "cameras": ps.cameras}


def _texture(capsys, seed_files, out: Path, *extra: object) -> tuple[int, str, dict]:
    photos = seed_files["photos"]
    code, _, err = run(
        capsys, "texture", seed_files["folder"] / "face.ply", "--images", *photos, "--out", out,
        "--quiet", *extra,
    )  # fmt: skip
    metrics = (
        json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else {}
    )
    return code, err, metrics


def test_seed_setup_vertex_colours_and_atlas(capsys, seed_files, tmp_path: Path) -> None:
    out = tmp_path / "run"
    cams = seed_files["folder"] / "cams.json"
    code, err, m = _texture(capsys, seed_files, out, "--cameras", cams, "--texture-size", "1024")
    assert code == 0 and err == "", err
    coloured = load(out / "vertex_colour.ply")
    got = np.asarray(coloured.vertex_colors, dtype=np.float64)
    value = psnr(got, seed_files["truth"])
    print(f"\nseed 002 set-up: per-vertex PSNR vs albedo {value:.2f} dB")
    assert value >= 35.0
    assert m["cameras_matched_by"] == "name" and m["checks"]["ok"]
    r = m["radiometric"]
    assert r["rms_after"]["value"] < 0.3 * r["rms_before"]["value"]
    gains = np.mean([r[f"photo_{k:02d}"]["gain"] for k in range(5)], axis=1)
    # corrections undo the exposure: about 1 / gain (gamma and white balance vary too)
    assert np.allclose(gains[1:], 1 / np.array([0.8, 1.2, 0.9, 1.1]), rtol=0.2), gains
    assert m["coverage"]["share_of_area_seen"] > 0.95
    textured = load(out / "textured.obj")
    assert textured.texture is not None and textured.uvs is not None
    assert textured.texture.shape[:2] == (1024, 1024)
    assert load(out / "textured.glb").texture is not None
    views = [v["psnr"]["value"] for v in m["views"].values()]
    print("re-rendered views vs photos (dB):", [round(v, 1) for v in views])
    assert min(views) > 30.0
    assert (out / "coverage.png").is_file() and len(list((out / "views").glob("*.png"))) == 5


def test_radiometric_correction_is_what_buys_the_psnr(capsys, seed_files, tmp_path: Path) -> None:
    out = tmp_path / "plain"
    code, _, _ = _texture(capsys, seed_files, out, "--cameras", seed_files["folder"] / "cams.json",
                          "--radiometric", "none", "--no-atlas", "--no-render")  # fmt: skip
    assert code == 0
    got = np.asarray(load(out / "vertex_colour.ply").vertex_colors, dtype=np.float64)
    value = psnr(got, seed_files["truth"])
    print(f"\nwithout radiometric correction: {value:.2f} dB")
    assert value < 32.0


def test_cameras_from_control_points_by_dlt(capsys, seed_files, tmp_path: Path) -> None:
    folder = seed_files["folder"]
    out = tmp_path / "dlt"
    code, err, m = _texture(capsys, seed_files, out, "--control", folder / "cp.csv",
                            "--observations", folder / "obs.csv", "--shared-intrinsics",
                            "--no-atlas")  # fmt: skip
    assert code == 0, err
    assert m["cameras_matched_by"] == "dlt"
    assert 0.2 < m["dlt"]["rms"]["value"] < 0.6  # 0.3 px noise per coordinate
    assert set(m["dlt"]) >= {f"photo_{k:02d}" for k in range(5)}
    got = np.asarray(load(out / "vertex_colour.ply").vertex_colors, dtype=np.float64)
    value = psnr(got, seed_files["truth"])
    print(f"\nDLT cameras: per-vertex PSNR {value:.2f} dB")
    assert value >= 30.0


def test_a_bare_list_of_cameras_matched_by_order(capsys, seed_files, tmp_path: Path) -> None:
    cams = [c.replace(name=f"cam{k}").to_dict() for k, c in enumerate(seed_files["cameras"])]
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(cams))
    out = tmp_path / "order"
    code, err, m = _texture(capsys, seed_files, out, "--cameras", bare, "--no-atlas",
                            "--no-render")  # fmt: skip
    assert code == 0, err
    assert m["cameras_matched_by"] == "order"


def test_bad_input_is_one_line_and_leaves_nothing(capsys, seed_files, tmp_path: Path) -> None:
    folder = seed_files["folder"]
    photos = seed_files["photos"]
    three = tmp_path / "three.json"
    write_cameras(list(seed_files["cameras"])[:3], three, unit="m")
    cams = list(seed_files["cameras"])
    small = tmp_path / "small.json"
    write_cameras([c.replace(width=320, height=240) for c in cams], small, unit="m")
    few = tmp_path / "few.csv"
    rows = (folder / "obs.csv").read_text().splitlines()
    keep = [rows[0], *[r for r in rows[1:] if not r.startswith("photo_02")]]
    keep += [r for r in rows[1:] if r.startswith("photo_02")][:4]
    few.write_text("\n".join(keep) + "\n")
    outside = tmp_path / "outside.csv"
    outside.write_text(rows[0] + "\n" + "\n".join(
        (r.rsplit(",", 2)[0] + ",900.0,100.0") if i == 1 else r for i, r in enumerate(rows[1:], 1)
    ) + "\n")  # fmt: skip
    cloud = tmp_path / "cloud.ply"
    save(seed_files["mesh"].to_pointcloud(), cloud)
    cases = [
        (("--cameras", three), "do not fit the 5 photos"),
        (("--cameras", small), "is for 320x240 px images"),
        (("--control", folder / "cp.csv", "--observations", few), "the DLT needs at least 6"),
        (("--control", folder / "cp.csv", "--observations", outside), "outside the 640x480"),
    ]
    for extra, message in cases:
        out = tmp_path / "bad"
        code, err, _ = _texture(capsys, seed_files, out, *extra)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and message in lines[0], (extra, err)
        assert not out.exists()
    code, _, err = run(capsys, "texture", cloud, "--images", *photos, "--cameras",
                       folder / "cams.json", "--out", tmp_path / "bad")  # fmt: skip
    assert (
        code == 2 and "texturing needs a triangle mesh" in err and not (tmp_path / "bad").exists()
    )


def test_a_photo_that_sees_nothing_is_a_warning(capsys, seed_files, tmp_path: Path) -> None:
    cams = list(seed_files["cameras"])
    away = cams[4].replace(t=cams[4].t + np.array([0.0, 0.0, -5.0]))  # the mesh behind it
    moved = tmp_path / "moved.json"
    write_cameras([*cams[:4], away], moved, unit="m")
    out = tmp_path / "run"
    photos = seed_files["photos"]
    code, _, err = run(capsys, "texture", seed_files["folder"] / "face.ply", "--images", *photos,
                       "--cameras", moved, "--out", out, "--no-atlas", "--no-render")  # fmt: skip
    assert code == 0 and "warning: photo_04.png sees nothing of the mesh" in err


@pytest.mark.slow
def test_real_spot_retextured_from_rendered_photos(capsys, data_dir: Path, tmp_path: Path) -> None:
    """The real textured spot, rendered into six photos with known cameras and exposures,
    re-textured from those photos alone: per-vertex colours against spot's own texture, and
    the re-rendered views against the photos."""
    from meshwright.synth.mesh_photos import cameras_around, mesh_photos, sample_texture

    folder = data_dir / "meshes/spot_textured"
    spot = load(folder / "spot_triangulated.obj")
    spot = spot.replace(texture=read_texture(folder / "spot_texture.png"))
    cams = cameras_around(spot, 6, width=640, height=480, up=(0, 1, 0))
    shots = mesh_photos(spot, cams, gains=[1.0, 0.85, 1.15, 0.9, 1.1, 0.95], noise=1.0, seed=1)
    names = [c.name for c in shots.cameras]
    photos = write_photos(tmp_path / "photos", list(shots.images), names)
    write_cameras(list(shots.cameras), tmp_path / "cams.json")
    bare = spot.replace(texture=None, uvs=None)
    save(bare, tmp_path / "spot.ply")
    out = tmp_path / "run"
    code, _, err = run(capsys, "texture", tmp_path / "spot.ply", "--images", *photos, "--cameras",
                       tmp_path / "cams.json", "--out", out, "--texture-size", "1024")  # fmt: skip
    assert code == 0, err
    m = json.loads((out / "metrics.json").read_text())
    # truth per vertex: spot's texture at the vertex's UV (first corner that uses it)
    first = np.full(spot.n_vertices, -1)
    first[spot.faces.ravel()[::-1]] = np.arange(spot.faces.size)[::-1]
    uv = np.asarray(spot.uvs).reshape(-1, 2)[first]
    truth = sample_texture(spot.texture, uv)
    got = np.asarray(load(out / "vertex_colour.ply").vertex_colors, dtype=np.float64)
    seen = m["coverage"]["share_of_area_seen"]
    value = psnr(got, truth)
    views = {k: round(v["psnr"]["value"], 1) for k, v in m["views"].items()}
    print(f"\nspot: coverage {seen:.3f}, per-vertex PSNR {value:.2f} dB, views {views}")
    assert seen > 0.9 and value > 25.0
    assert min(views.values()) > 28.0


@pytest.mark.slow
def test_temple_from_its_sixteen_real_photos(capsys, data_dir: Path, tmp_path: Path) -> None:
    """The Middlebury temple: a visual hull from the silhouettes, textured from the 16 real
    photos with their real cameras; photo-consistency per view is reported."""
    from meshwright.surface.visual_hull import silhouettes_from_images, visual_hull

    folder = data_dir / "multiview/temple_sparse_ring"
    cams = load(folder / "templeSR_par.txt")
    photos = sorted(folder.glob("*.png"))
    images = [read_texture(p) for p in photos]
    hull = visual_hull(silhouettes_from_images(images), cams, resolution=96)
    save(hull, tmp_path / "temple.ply")
    write_cameras(list(cams), tmp_path / "cams.json", unit="m")
    out = tmp_path / "run"
    code, _, err = run(capsys, "texture", tmp_path / "temple.ply", "--images", *photos,
                       "--cameras", tmp_path / "cams.json", "--out", out,
                       "--texture-size", "1024")  # fmt: skip
    assert code == 0, err
    m = json.loads((out / "metrics.json").read_text())
    views = {k: round(v["psnr"]["value"], 1) for k, v in m["views"].items()}
    loo = {k: round(v["psnr_leave_one_out"]["value"], 1) for k, v in m["views"].items()}
    print(f"\ntemple photo-consistency per view (dB): {views}")
    print(f"leave-one-out (vertex colours from the other 15 photos, dB): {loo}")
    assert len(views) == 16 and np.median(list(views.values())) > 20.0
    assert np.median(list(loo.values())) > 15.0
    assert m["coverage"]["share_of_area_seen"] > 0.7  # measured 0.80: no camera sees under the base
