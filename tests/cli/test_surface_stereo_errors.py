"""Surface, stereo and register commands as a user meets them: bad input gives one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from meshwright.core import PointCloud
from meshwright.io import save
from tests.cli.test_cli import run_cli


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bad_inputs")
    two = folder / "two.ply"
    save(PointCloud(np.array([[0.0, 0, 0], [1.0, 1, 1]])), two)
    line = folder / "line.xyz"
    line.write_text("\n".join(f"{t} {2 * t} {3 * t}" for t in np.linspace(0, 1, 50)))
    grey = folder / "grey.png"
    Image.fromarray(np.full((60, 80), 128, np.uint8)).save(grey)
    small = folder / "small.png"
    Image.fromarray(np.full((40, 50), 128, np.uint8)).save(small)
    truncated = folder / "truncated.pfm"
    truncated.write_bytes(b"Pf\n80 60\n-1.0\n" + b"\x00" * 100)
    return {"two": two, "line": line, "grey": grey, "small": small, "pfm": truncated}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("mesh", "delaunay", "{two}", "--out", "{out}/m.ply"), "at least 3 points"),
        (("mesh", "delaunay", "{line}", "--out", "{out}/m.ply"), "onto a line"),
        (("mesh", "poisson", "{two}", "--out", "{out}/m.ply"), "at least 10 points"),
        (("mesh", "fill-holes", "{two}", "--out", "{out}/m.ply"), "not a triangle mesh"),
        (("quality", "{two}", "--json", "{out}/q.json"), "not a triangle mesh"),
        (("nurbs", "fit", "{two}", "--out", "{out}/n"), "control net"),
        (("register", "{two}", "{two}", "--out", "{out}/r", "--up", "sideways"), "signed axis"),
        (("stereo", "disparity", "{grey}", "{small}", "--out", "{out}/d.pfm"), "one size"),
        (("evaluate", "stereo", "{pfm}", "{grey}", "--gt-scale", "1", "--json", "{out}/e.json"),
         "pfm"),
    ],
)  # fmt: skip
def test_bad_input_prints_one_line_and_exits_2(
    inputs: dict[str, Path], tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    res = run_cli(*(a.format(out=tmp_path, **inputs) for a in args))
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and not ln.startswith("  ")]
    assert lines and lines[-1].startswith("error:"), res.stderr
    assert "Traceback" not in res.stderr
    assert message.lower() in res.stderr.lower(), res.stderr
    assert not any(tmp_path.iterdir()), "no output may be left behind"
