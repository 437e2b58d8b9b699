"""Which views enter a board calibration, and why the others are left out.

Shared by :mod:`meshwright.calib.mono` and :mod:`meshwright.calib.stereo`:

- images whose size differs from that of most images (a stray photo among the board views)
  are skipped with a warning naming them, or refused with ``strict``
  (:func:`drop_odd_sizes`, :func:`drop_odd_pairs` for stereo pairs);
- a board found in no image is an error naming the images (:func:`not_found_error`);
- the worst view whose RMS exceeds ``reject_factor`` x the median view RMS, or ``max_rms``,
  is dropped and the fit repeated, one view at a time, until every view passes
  (:func:`rejection_reason`, :func:`fit_rejecting_worst`).

Each view left out becomes a :class:`RejectedView` with its reason.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from meshwright.calib.board import CalibrationBoard, PatternDetection
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.progress import warn

T = TypeVar("T")
F = TypeVar("F")


@dataclass(frozen=True)
class RejectedView:
    """A view left out of a calibration, and why.

    Attributes:
        name: image name (``left | right`` names for stereo pairs).
        reason: why (board not found, RMS above the limit, ...).
        rms: its RMS when it was rejected, px; None if it never entered a calibration.
    """

    name: str
    reason: str
    rms: float | None = None


def size_text(size: tuple[int, int]) -> str:
    """``640x480``."""
    return f"{size[0]}x{size[1]}"


def majority_image_size(detections: Sequence[PatternDetection], label: str = "") -> tuple[int, int]:
    """The (width, height) most of the images have (ties: the one more boards were found in).

    Raises:
        ValidationError: no size is shared by more images (or boards) than every other one,
            so the odd ones cannot be told apart.
    """
    counts = Counter(d.image_size for d in detections)
    found = Counter(d.image_size for d in detections if d.found)
    ranked = sorted(counts, key=lambda size: (counts[size], found[size]), reverse=True)
    if len(ranked) > 1 and (counts[ranked[0]], found[ranked[0]]) == (
        counts[ranked[1]],
        found[ranked[1]],
    ):
        listing = ", ".join(f"{size_text(s)} ({counts[s]} images)" for s in ranked)
        raise ValidationError(
            f"{label}the calibration images have {len(ranked)} sizes and none is shared by "
            f"most of them: {listing}; give the images of one camera at one resolution"
        )
    return ranked[0]


def odd_size_text(odd: Sequence[PatternDetection]) -> str:
    """``left.jpg 612x459`` listing of images (at most 12 named)."""
    shown = ", ".join(f"{d.name} {size_text(d.image_size)}" for d in odd[:12])
    return shown + (f", ... ({len(odd)} in all)" if len(odd) > 12 else "")


def drop_odd_sizes(
    detections: Sequence[PatternDetection], *, strict: bool = False, label: str = ""
) -> tuple[list[PatternDetection], tuple[int, int], tuple[RejectedView, ...]]:
    """Leave out the images whose size differs from that of most images.

    Args:
        detections: one per image.
        strict: refuse odd sizes (ValidationError) instead of skipping them.
        label: prefix of messages (``"left camera: "``).

    Returns:
        (kept detections, their common (width, height), skipped images with the reason);
        a warning names the skipped images.

    Raises:
        ValidationError: odd sizes with ``strict``, or no size shared by most images.
    """
    size = majority_image_size(detections, label)
    odd = [d for d in detections if d.image_size != size]
    if not odd:
        return list(detections), size, ()
    kept = [d for d in detections if d.image_size == size]
    if strict:
        raise ValidationError(
            f"{label}all calibration images must have the same size, but {len(odd)} of "
            f"{len(detections)} differ from the others' {size_text(size)} px: "
            f"{odd_size_text(odd)} (refused by --strict; without it they are skipped)"
        )
    warn(
        f"{label}skipped {len(odd)} image(s) whose size differs from the other {len(kept)} "
        f"images' {size_text(size)} px: {odd_size_text(odd)}"
    )
    skipped = tuple(
        RejectedView(
            d.name,
            f"image size {size_text(d.image_size)} px differs from the other images' "
            f"{size_text(size)} px",
        )
        for d in odd
    )
    return kept, size, skipped


def rejection_reason(
    rms: np.ndarray, reject_factor: float | None, max_rms: float | None
) -> tuple[int, str] | None:
    """Index and reason of the worst view to reject, or None when every view passes.

    A view is rejected when its RMS exceeds ``reject_factor`` x the median RMS, or
    ``max_rms`` px.
    """
    worst = int(np.argmax(rms))
    value = float(rms[worst])
    median = float(np.median(rms))
    if reject_factor is not None and value > reject_factor * median:
        return worst, (f"RMS {value:.3f} px > {reject_factor:g} x median view RMS {median:.3f} px")
    if max_rms is not None and value > max_rms:
        return worst, f"RMS {value:.3f} px > max-rms {max_rms:g} px"
    return None


def not_found_error(
    detections: Sequence[PatternDetection], board: CalibrationBoard, label: str = ""
) -> TooFewPointsError:
    """The error for a board found in no image, naming the images."""
    names = [d.name for d in detections]
    shown = ", ".join(names[:12]) + (f", ... ({len(names)} in all)" if len(names) > 12 else "")
    hint = (
        "check --pattern (inner corners COLSxROWS for a chessboard: a board of 10 x 7 squares "
        "is 9x6) and --board"
        if board.kind == "chessboard"
        else "check --pattern (circles per row x per column) and --board"
    )
    return TooFewPointsError(
        f"{label}the {board.kind} {board.pattern[0]}x{board.pattern[1]} was not found in any "
        f"of the {len(names)} images: {shown}; {hint}"
    )


def drop_odd_pairs(
    lefts: list[PatternDetection], rights: list[PatternDetection], strict: bool
) -> tuple[
    list[PatternDetection], list[PatternDetection], tuple[int, int], tuple[RejectedView, ...]
]:
    """Drop the pairs where either image's size differs from most of its camera's images.

    Returns:
        (kept left, kept right, the common (width, height), the dropped pairs with reasons);
        a warning names the dropped pairs.

    Raises:
        ValidationError: the cameras' common sizes differ, or odd sizes with ``strict``.
    """
    size = majority_image_size(lefts, "left camera: ")
    size_r = majority_image_size(rights, "right camera: ")
    if size_r != size:
        raise ValidationError(
            f"left and right images differ in size: {size[0]}x{size[1]} and "
            f"{size_r[0]}x{size_r[1]} px"
        )
    odd = [d for d in (*lefts, *rights) if d.image_size != size]
    if not odd:
        return lefts, rights, size, ()
    if strict:
        raise ValidationError(
            f"all calibration images must have the same size, but {len(odd)} of "
            f"{len(lefts) + len(rights)} differ from the others' {size[0]}x{size[1]} px: "
            f"{odd_size_text(odd)} (refused by --strict; without it their pairs are skipped)"
        )
    kept_l: list[PatternDetection] = []
    kept_r: list[PatternDetection] = []
    skipped: list[RejectedView] = []
    for dl, dr in zip(lefts, rights, strict=True):
        bad = [d for d in (dl, dr) if d.image_size != size]
        if bad:
            what = " and ".join(f"{d.name} is {d.image_size[0]}x{d.image_size[1]} px" for d in bad)
            skipped.append(
                RejectedView(
                    f"{dl.name} | {dr.name}",
                    f"{what}, the other images {size[0]}x{size[1]} px",
                )
            )
        else:
            kept_l.append(dl)
            kept_r.append(dr)
    warn(
        f"skipped {len(skipped)} stereo pair(s) with an image whose size differs from the "
        f"other images' {size[0]}x{size[1]} px: "
        + "; ".join(r.name for r in skipped[:12])
        + (f"; ... ({len(skipped)} in all)" if len(skipped) > 12 else "")
        + f" ({odd_size_text(odd)})"
    )
    return kept_l, kept_r, size, tuple(skipped)


def rejected_listing(items: Sequence[RejectedView]) -> str:
    """``. Rejected: a.jpg: reason; ...`` for an error message, or ``""`` for none."""
    listing = "; ".join(f"{r.name}: {r.reason}" for r in items)
    return f". Rejected: {listing}" if listing else ""


def fit_rejecting_worst(
    items: Sequence[T],
    fit: Callable[[list[T]], F],
    per_view_rms: Callable[[F], np.ndarray],
    *,
    name: Callable[[T], str],
    reject_factor: float | None,
    max_rms: float | None,
    min_views: int,
    too_few: Callable[[list[T], list[RejectedView]], Exception],
) -> tuple[F, list[T], list[RejectedView]]:
    """Fit ``items``; while :func:`rejection_reason` names a worst view, drop it and refit.

    Args:
        items: the views (detections, pairs), in input order.
        fit: the fit of a list of views.
        per_view_rms: (n,) RMS per view of a fit, px, in the order of its views.
        name: a view's name (for its :class:`RejectedView`).
        reject_factor, max_rms: see :func:`rejection_reason`.
        min_views: fewest views to fit.
        too_few: the error to raise when fewer than ``min_views`` views are left, given the
            views left and those rejected so far.

    Returns:
        (the last fit, the views it used, the views rejected with reason and RMS, in order of
        rejection).
    """
    kept = list(items)
    dropped: list[RejectedView] = []
    while True:
        if len(kept) < min_views:
            raise too_few(kept, dropped)
        result = fit(kept)
        rms = per_view_rms(result)
        verdict = rejection_reason(rms, reject_factor, max_rms)
        if verdict is None:
            return result, kept, dropped
        worst, reason = verdict
        dropped.append(RejectedView(name(kept[worst]), reason, float(rms[worst])))
        del kept[worst]
