"""Disparity accuracy and time: meshwright's matcher + checks + refinement vs plain OpenCV SGBM.

Run: ``.venv/bin/python benchmarks/bench_stereo.py [tsukuba venus aloe]`` (needs
``../shared/data``).

Pairs: Middlebury 2001 tsukuba (im3/im4, GT disp3 / 16), venus (im2/im6, GT disp2 / 8), and
Middlebury 2006 aloe at full size (aloeL/aloeR, GT aloeGT value 1: checked below against the
SGBM output, median ratio estimate / GT, which must be 1.00 for a full-size GT in the same
orientation).

Reference: OpenCV SGBM with LIBRARIES.md's parameters (3-way, block 5, P1 = 8*3*25,
P2 = 32*3*25, uniqueness 10, speckle 100/2), numDisparities both the range meshwright
estimates (same search range as ours) and the tightest multiple of 16 above the GT maximum.
Ours: :func:`meshwright.stereo.refine.stereo_disparity` with derived parameters (left + right
SGBM, uniqueness / left-right / speckle tests, refinement), every refinement method.

Scores over all pixels with ground truth, holes counted as bad (:mod:`meshwright.evaluate.stereo`).
Times are best of 3 (1 for aloe), seconds; "x sgbm" is our time over the reference SGBM time at
the same search range. The range estimate is timed on its own (run once per pair).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from meshwright.evaluate.stereo import evaluate_disparity
from meshwright.stereo.refine import METHODS, StereoDisparity, stereo_disparity
from meshwright.stereo.sgm import (
    SgmMode,
    SgmParams,
    compute_disparity,
    derive_sgm_params,
    estimate_disparity_range,
    round_up_16,
    seed_sgm_params,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "stereo"
PAIRS = {
    "tsukuba": (
        "middlebury/tsukuba/im3.png",
        "middlebury/tsukuba/im4.png",
        "middlebury/tsukuba/disp3.pgm",
        16,
    ),
    "venus": (
        "middlebury/venus/im2.png",
        "middlebury/venus/im6.png",
        "middlebury/venus/disp2.pgm",
        8,
    ),
    "aloe": ("aloe/aloeL.jpg", "aloe/aloeR.jpg", "aloe/aloeGT.png", 1),
}


def best_of(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def read_rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"cannot read {path}")
    return np.ascontiguousarray(img[..., ::-1])


def read_gt(path: Path) -> np.ndarray:
    gt = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if gt is None:
        raise SystemExit(f"cannot read {path}")
    return np.asarray(gt)


def row(
    name: str,
    label: str,
    disparity: np.ndarray,
    gt: np.ndarray,
    scale: float,
    t: float,
    t_ref: float,
) -> None:
    s = evaluate_disparity(disparity, gt, gt_scale=scale).all
    print(
        f"{name:8s} {label:26s} {s.bad[1.0]:7.2%} {s.bad[2.0]:7.2%} {s.bad[4.0]:7.2%} "
        f"{s.density:8.2%} {s.rms:7.3f} {t:8.4f} {t / t_ref:7.2f}"
    )


def bench(name: str) -> None:
    lname, rname, gname, scale = PAIRS[name]
    left, right = read_rgb(DATA / lname), read_rgb(DATA / rname)
    gt = read_gt(DATA / gname)
    repeat = 1 if left.size > 2_000_000 else 3
    t_range, rng = best_of(lambda: estimate_disparity_range(left, right), 1)
    truth = gt.astype(np.float64) / scale
    lo, hi = truth[truth > 0].min(), truth.max()
    print(
        f"{name}: {left.shape[1]}x{left.shape[0]}, GT {lo:.1f}..{hi:.1f} px, estimated range "
        f"{rng.min_disparity}..{rng.max_disparity} px from {rng.n_matches} ORB matches + "
        f"coarse SGBM in {t_range:.3f} s"
    )
    ref = seed_sgm_params(rng.num_disparities)
    ref = SgmParams(**{**ref.__dict__, "min_disparity": rng.min_disparity})
    t_ref, plain = best_of(
        lambda: compute_disparity(left, right, ref, with_right=False, pad_borders=False), repeat
    )
    tight = seed_sgm_params(round_up_16(hi + 1))
    t_tight, plain_tight = best_of(
        lambda: compute_disparity(left, right, tight, with_right=False, pad_borders=False), repeat
    )
    ok = np.isfinite(plain.left) & (truth > 0) & (plain.left > 0)
    print(f"  GT check: median(SGBM / GT) = {np.median(plain.left[ok] / truth[ok]):.3f}")
    head = ["bad-1", "bad-2", "bad-4", "density", "rms px", "time s", "x sgbm"]
    print(f"{'pair':8s} {'method':26s} " + " ".join(f"{h:>7s}" for h in head))
    row(name, f"sgbm ref, nd {ref.num_disparities}", plain.left, gt, scale, t_ref, t_ref)
    label = f"sgbm ref, nd {tight.num_disparities} (GT)"
    row(name, label, plain_tight.left, gt, scale, t_tight, t_ref)
    modes: tuple[SgmMode, ...] = ("3way",) if left.size > 2_000_000 else ("3way", "hh")
    for mode in modes:  # HH on aloe takes several seconds
        params = derive_sgm_params(left, right, disparity_range=rng, mode=mode)
        for method in (None, *METHODS, "wls unclipped"):

            def ours(p: SgmParams = params, m: Any = method) -> StereoDisparity:
                if m == "wls unclipped":
                    return stereo_disparity(left, right, params=p, refine="wls", max_change=None)
                return stereo_disparity(left, right, params=p, refine=m)

            t, res = best_of(ours, repeat)
            label = f"ours {mode} b{params.block_size} {method or 'checks only'}"
            row(name, label, res.disparity, gt, scale, t, t_ref)
    print()


def main(argv: list[str]) -> None:
    cv2.setNumThreads(2)
    for name in argv or list(PAIRS):
        bench(name)


if __name__ == "__main__":
    main(sys.argv[1:])
