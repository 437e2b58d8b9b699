"""The run-folder convention: config.json, metrics.json, report.html, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pydantic import BaseModel, Field

from meshwright import __version__
from meshwright.core.errors import ConfigError, FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.report.metrics import quantity, read_metrics
from meshwright.report.run import open_run, read_run_config


class StereoConfig(BaseModel):
    block_size: int = 5
    """SGBM block size, px."""
    max_disparity: float = 64.0
    unit: str = "mm"
    roi: tuple[int, int] = (10, 20)
    tags: list[str] = Field(default_factory=lambda: ["a", "b"])


def test_config_round_trip_from_pydantic_model(tmp_path: Path) -> None:
    cfg = StereoConfig(block_size=7)
    run = open_run(
        tmp_path / "out",
        pipeline="stereo",
        config=cfg,
        command=["meshwright", "stereo", "--block-size", "7"],
    )
    record = read_run_config(tmp_path / "out")
    assert record["pipeline"] == "stereo"
    assert record["meshwright_version"] == __version__
    assert record["command"] == ["meshwright", "stereo", "--block-size", "7"]
    assert record["created"].startswith(str(run.created.year))
    assert StereoConfig.model_validate(record["config"]) == cfg
    assert record == read_run_config(tmp_path / "out" / "config.json")


def test_full_run_writes_metrics_and_report(tmp_path: Path) -> None:
    out = tmp_path / "run"
    mesh = Mesh.from_trimesh(trimesh.creation.icosphere(subdivisions=2))
    config = {"voxel": np.float64(0.5), "unit": "mm"}
    command = ["meshwright", "laser", "--out", "my dir"]
    with open_run(out, pipeline="laser", config=config, command=command) as run:
        run.add_input("scan", "frames/step_1.jpg")
        run.add_metric("sphere.radius", 25.013, unit="mm")
        run.add_metric("sphere.n_points", np.int64(1234))
        run.add_metrics({"rms": quantity(0.08, "mm"), "nan": float("nan")}, prefix="fit")
        png = run.render(
            "sphere, iso", mesh, "renders/sphere.png", width=120, height=90, backend="software"
        )
        run.add_note("3 malformed lines skipped")
        run.add_warning("<script>bad()</script>")
        run.add_section("Method", "Laser-plane triangulation.")
        assert run.path("meshes/sphere.ply") == out / "meshes" / "sphere.ply"
        assert (out / "meshes").is_dir()
    assert run.finished and png == out / "renders" / "sphere.png" and png.is_file()
    metrics = read_metrics(out / "metrics.json")
    assert metrics["sphere"] == {"radius": {"unit": "mm", "value": 25.013}, "n_points": 1234}
    assert metrics["fit"] == {"rms": {"unit": "mm", "value": 0.08}, "nan": None}
    assert metrics["run"]["wall_time"]["unit"] == "s" and metrics["run"]["wall_time"]["value"] >= 0
    text = (out / "report.html").read_text()
    assert 'src="renders/sphere.png"' in text and "25.01" in text and "sphere.radius" in text
    assert "&lt;script&gt;bad()&lt;/script&gt;" in text and "<script>" not in text
    assert "3 malformed lines skipped" in text and "Laser-plane triangulation." in text
    assert "frames/step_1.jpg" in text and "&quot;voxel&quot;: 0.5" in text
    assert "<code>meshwright laser --out &#x27;my dir&#x27;</code>" in text
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json",
        "meshes",
        "metrics.json",
        "renders",
        "report.html",
    ]


def test_failed_run_still_writes_report_and_reraises(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with (
        pytest.raises(RuntimeError, match="disk on fire"),
        open_run(out, pipeline="rgbd", config={}) as run,
    ):
        run.add_metric("frames", 3)
        raise RuntimeError("disk on fire")
    assert read_metrics(out / "metrics.json")["frames"] == 3
    assert "run failed: RuntimeError: disk on fire" in (out / "report.html").read_text()
    assert read_run_config(out)["config"] == {}


def test_finish_by_hand_can_be_called_again(tmp_path: Path) -> None:
    run = open_run(tmp_path, pipeline="texture", config={"a": 1}, title="Texture <b>")
    first = run.finish()
    run.add_metric("late", 1)
    assert run.finish() == first
    assert read_metrics(tmp_path / "metrics.json")["late"] == 1
    assert "Texture &lt;b&gt;" in first.read_text()


def test_path_refuses_escaping_names(tmp_path: Path) -> None:
    run = open_run(tmp_path, pipeline="p", config={})
    for bad in ("../x.ply", "/etc/passwd", "a/../../b", ""):
        with pytest.raises(ValidationError, match="inside the run folder"):
            run.path(bad)


def test_open_run_errors(tmp_path: Path) -> None:
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "old.txt").write_text("x")
    with pytest.raises(ConfigError, match="not empty"):
        open_run(tmp_path / "busy", pipeline="p", config={}, exist_ok=False)
    open_run(tmp_path / "busy", pipeline="p", config={})  # allowed by default
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        open_run(tmp_path / "file", pipeline="p", config={})
    with pytest.raises(ConfigError, match="`pipeline`"):
        open_run(tmp_path / "a", pipeline=" ", config={})
    with pytest.raises(ConfigError, match="must be a mapping"):
        open_run(tmp_path / "a", pipeline="p", config=[1, 2])
    with pytest.raises(ConfigError, match=r"config\.bad"):
        open_run(tmp_path / "a", pipeline="p", config={"bad": object()})


def test_read_run_config_errors(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such run config file"):
        read_run_config(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"pipeline": "p"}))
    with pytest.raises(FormatError, match="not a meshwright run config"):
        read_run_config(tmp_path)


def test_relative_out_dir_links_images_correctly(tmp_path, monkeypatch) -> None:
    """A run folder given relative to the working directory (as `--out demo_out`)."""
    import numpy as np

    from meshwright.report.images import save_image
    from meshwright.report.run import open_run

    monkeypatch.chdir(tmp_path)
    with open_run("rel_out", pipeline="test", config={}) as run:
        save_image(np.full((8, 8, 3), 200, np.uint8), run.path("a.png"))
        run.add_image("picture", run.path("a.png"))
        run.add_image("by name", "a.png")
    html = (tmp_path / "rel_out" / "report.html").read_text()
    assert "is missing" not in html
    assert html.count('src="a.png"') == 2
