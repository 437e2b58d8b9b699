"""The RGB-D run's report: trajectory top view, per-frame tracking residuals and inlier
fractions, failures, renders of the model, accuracy against a reference when there is one.

Presents what :func:`meshwright.pipelines.rgbd.run_rgbd` computed; the two accuracy helpers
only compare its outputs with the reference (evaluation functions of the layers).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.frames import Trajectory
from meshwright.core.mesh import Mesh
from meshwright.report.metrics import quantity


def _common(
    trajectory: Trajectory, reference: Trajectory
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    ref_ids = {int(k): j for j, k in enumerate(np.asarray(reference.frame_ids).tolist())}
    ids = [int(k) for k in np.asarray(trajectory.frame_ids).tolist() if int(k) in ref_ids]
    est_m = trajectory.as_matrices()
    pos = {int(k): j for j, k in enumerate(np.asarray(trajectory.frame_ids).tolist())}
    ref_m = reference.as_matrices()
    return (
        np.stack([est_m[pos[k]] for k in ids]) if ids else np.zeros((0, 4, 4)),
        np.stack([ref_m[ref_ids[k]] for k in ids]) if ids else np.zeros((0, 4, 4)),
        ids,
    )


def aligned_to_first(estimated: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``estimated`` (n, 4, 4) moved so that its first pose equals the reference's first."""
    if not len(estimated):
        return estimated
    A = reference[0] @ np.linalg.inv(estimated[0])
    return np.einsum("ij,njk->nik", A, estimated)


def trajectory_accuracy(trajectory: Trajectory, reference: Trajectory) -> dict[str, Any]:
    """ATE (first frame aligned, and rigidly aligned) and RPE of ``trajectory`` against
    ``reference`` on the frames both hold, metres and degrees."""
    from meshwright.evaluate.trajectory import absolute_trajectory_error, relative_pose_error

    est, ref, ids = _common(trajectory, reference)
    if len(ids) < 2:
        return {"frames_compared": len(ids), "note": "fewer than 2 frames in common"}
    ate = absolute_trajectory_error(est, ref, align="first")
    ate_se3 = absolute_trajectory_error(est, ref, align="se3")
    rpe = relative_pose_error(est, ref, delta=1)
    return {
        "frames_compared": len(ids),
        "ate_first_frame_aligned": {k: quantity(float(v), "m") for k, v in ate.items()},
        "ate_rigidly_aligned": {k: quantity(float(v), "m") for k, v in ate_se3.items()},
        "rpe_per_frame": {
            "translation_rmse": quantity(float(rpe["translation_rmse"]), "m"),
            "rotation_rmse": quantity(float(rpe["rotation_rmse_deg"]), "deg"),
        },
    }


def surface_accuracy(mesh: Mesh, truth: Mesh) -> tuple[dict[str, Any], np.ndarray]:
    """Distances from the model's vertices to the true surface (accuracy) and from the true
    surface's vertices that the model covers (within 2 cm) to the model, millimetres; and the
    (n_vertices,) distances of the model's vertices to the truth, metres."""
    from meshwright.evaluate import distance_statistics, point_to_mesh_distances

    to_truth = point_to_mesh_distances(mesh.vertices, truth)
    back = point_to_mesh_distances(truth.vertices, mesh)
    covered = back < 0.02

    def mm(d: np.ndarray) -> dict[str, Any]:
        st = distance_statistics(d)
        return {k: (int(v) if k == "count" else quantity(1000.0 * v, "mm")) for k, v in st.items()}

    return {
        "model_to_truth": mm(to_truth),
        "truth_to_model": mm(back[covered]) if covered.any() else {"count": 0},
        "truth_covered_share": float(covered.mean()),
    }, to_truth


def _value(q: Any) -> Any:
    return q["value"] if isinstance(q, dict) and "value" in q else q


def add_report(
    run: Any,
    fusion: Any,
    trajectory: Trajectory,
    reference: Trajectory | None,
    mesh: Mesh,
    metrics: dict[str, Any],
    *,
    render: bool = True,
    error: np.ndarray | None = None,
) -> None:
    """Pictures, tables and the summary of an RGB-D run."""
    from meshwright.report.images import save_image
    from meshwright.report.plots import line_plot_image, top_view_image

    tr = metrics["tracking"]
    run.add_summary("frames placed", f"{tr['frames_placed']} of {metrics['input']['frames']}")
    run.add_summary("tracking failures", tr["frames_failed"])
    acc = metrics.get("trajectory_accuracy", {})
    if "ate_first_frame_aligned" in acc:
        run.add_summary(
            "trajectory error (ATE, first frame aligned), RMS",
            quantity(1000.0 * _value(acc["ate_first_frame_aligned"]["rmse"]), "mm"),
        )
    surf = metrics.get("surface_accuracy")
    if surf:
        run.add_summary("model vs true surface, RMS", surf["model_to_truth"]["rms"])
    run.add_summary("model", f"{mesh.n_vertices:,} vertices, {mesh.n_faces:,} triangles")
    run.add_summary("frames per second", round(float(metrics["speed"]["frames_per_second"]), 1))

    mats = trajectory.as_matrices()
    paths: list[tuple[str, np.ndarray]] = [("estimated", mats[:, :3, 3])]
    if reference is not None:
        est, ref, _ = _common(trajectory, reference)
        if len(est) >= 2:
            al = aligned_to_first(est, ref)
            paths = [
                ("estimated (first frame aligned)", al[:, :3, 3]),
                ("reference", ref[:, :3, 3]),
            ]
    pos = np.concatenate([p for _, p in paths])
    up = int(np.argmin(pos.std(axis=0))) if len(pos) > 2 else 1
    save_image(
        top_view_image(paths, title="camera trajectory, top view", up_axis=up),
        run.path("trajectory_top.png"),
    )
    run.add_image("camera trajectory seen from above", run.path("trajectory_top.png"))

    recs = fusion.records
    idx = np.asarray([r.index for r in recs], dtype=np.float64)
    failed = [r.index for r in recs if r.how == "failed"]
    if any(np.isfinite(r.rmse) for r in recs):
        save_image(
            line_plot_image(
                idx,
                [("point-to-plane RMS", np.asarray([1000.0 * r.rmse for r in recs]))],
                title="tracking residual per frame (red ticks: failed frames)",
                x_label="frame",
                y_label="mm",
                marks=failed,
            ),
            run.path("tracking_residual.png"),
        )
        run.add_image("tracking residual per frame", run.path("tracking_residual.png"))
        save_image(
            line_plot_image(
                idx,
                [("inlier fraction", np.asarray([r.inlier_fraction for r in recs]))],
                title="share of pixels matched by the tracker per frame",
                x_label="frame",
                y_label="fraction",
                marks=failed,
            ),
            run.path("tracking_inliers.png"),
        )
        run.add_image("tracking inlier fraction per frame", run.path("tracking_inliers.png"))
    if tr["failed"]:
        run.add_section(
            "frames whose tracking failed (not fused)",
            {f["frame"]: f["reason"] for f in tr["failed"][:50]},
        )
    run.add_section(
        "time per stage",
        {k: f"{_value(v):.2f} s" for k, v in metrics["timings"].items()},
    )
    if render:
        run.render("fused model, vertex colours", mesh, "mesh_iso.png")
        run.render("fused model, shaded", mesh.replace(vertex_colors=None), "mesh_shaded.png")
        if error is not None:
            run.render(
                "model coloured by its distance to the true surface (0..10 mm)",
                mesh.replace(vertex_attributes={"error": error}),
                "mesh_error.png",
                color_by="error",
                value_range=(0.0, 0.01),
                colormap="turbo",
            )
