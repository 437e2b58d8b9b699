"""Compile (and cache) the numba kernels of the RGB-D pipeline once, at set-up.

``python -m meshwright._warmup`` runs the demo's pipeline on a tiny synthetic sequence into a
temporary folder: every kernel it uses is compiled with the argument types of a real run and
stored in numba's cache, so the first ``meshwright demo`` or ``meshwright rgbd`` does not pay
for the compilation. Safe to run repeatedly (a warm cache makes it take a few seconds).
"""

from __future__ import annotations

import tempfile
import time


def warm_up() -> float:
    """Run the tiny sequence; returns the seconds it took."""
    from meshwright.core import progress

    start = time.perf_counter()
    was_quiet = progress.is_quiet()
    progress.set_quiet(True)
    try:
        _run()
    finally:
        progress.set_quiet(was_quiet)
    return time.perf_counter() - start


def _run() -> None:
    from meshwright.pipelines.demo import DemoConfig, demo_sequence
    from meshwright.pipelines.rgbd import RGBDConfig, run_rgbd

    with tempfile.TemporaryDirectory() as tmp:
        cfg = DemoConfig(n_frames=4, sweep_deg=12.0, width=96, height=72, render=False)
        source, truth_poses, _ = demo_sequence(cfg)
        config = RGBDConfig(voxel=0.01, max_depth=3.0, render=False, keyframe_every=1)
        run_rgbd(config, source, tmp, reference=truth_poses, command=["warm-up"])


if __name__ == "__main__":
    print(f"meshwright: numba kernels compiled and cached in {warm_up():.0f} s")
