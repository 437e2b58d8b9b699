"""Background masks: the seed's Canny mask and the depth / GrabCut masks, measured on a face."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.stereo.masks import (
    apply_mask,
    disparity_mask,
    edge_mask,
    grabcut_mask,
    largest_component,
    mask_scores,
)
from meshwright.synth.scene import face_scene
from meshwright.synth.stereo import default_stereo_view, rectified_stereo_pair


@pytest.fixture(scope="module")
def face():  # type: ignore[no-untyped-def]
    """A rectified face-scene pair, its true face mask and an OpenCV SGBM disparity."""
    scene = face_scene()
    cam = default_stereo_view(scene, width=256, height=192)
    pair = rectified_stereo_pair(scene, cam, baseline=0.1)
    truth = pair.left.labels == scene.find("face")
    grey = [cv2.cvtColor(np.asarray(r.image), cv2.COLOR_RGB2GRAY) for r in (pair.left, pair.right)]
    sgbm = cv2.StereoSGBM_create(
        0,
        64,
        5,
        P1=8 * 25,
        P2=32 * 25,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    d = sgbm.compute(*grey).astype(np.float64) / 16.0
    d[d < 0] = np.nan
    return pair, truth, d


def test_seed_edge_mask_keeps_the_textured_background(face) -> None:  # type: ignore[no-untyped-def]
    pair, truth, _ = face
    scores = mask_scores(edge_mask(pair.left.image), truth)
    # measured at 256x192: IoU 0.145, precision 0.145, recall 1.0 -- the whole textured ground
    # disc stays in (seed 003's own finding: shoulders and clothes)
    assert scores.recall > 0.98
    assert scores.iou < 0.3 and scores.precision < 0.3


def test_depth_mask_and_grabcut_find_the_face(face) -> None:  # type: ignore[no-untyped-def]
    pair, truth, d = face
    depth = disparity_mask(d, threshold=1.0)
    s_depth = mask_scores(depth, truth)
    refined = grabcut_mask(pair.left.image, depth)
    s_cut = mask_scores(refined, truth)
    # measured at 256x192 (SGBM, 74 % valid): plane-fit depth mask IoU 0.80 (precision 1.00,
    # recall 0.80: the face's flat rim is within 1 px of the ground; 0.90 with threshold
    # 0.5 px); 'far' (Otsu) 0.29; GrabCut seeded from the depth mask IoU 0.9998
    assert s_depth.precision > 0.98 and s_depth.iou > 0.7
    assert s_cut.iou > 0.98 and s_cut.iou > s_depth.iou
    # a grabcut seeded from the seed's mask cannot recover: the seed holds the background
    seeded_by_edges = mask_scores(grabcut_mask(pair.left.image, edge_mask(pair.left.image)), truth)
    assert seeded_by_edges.iou < 0.3


def test_far_background_and_plane_on_analytic_disparity() -> None:
    rows, cols = np.mgrid[0:120, 0:160]
    plane = 20.0 + 0.05 * cols + 0.12 * rows  # a tilted ground plane in disparity space
    box = (rows > 40) & (rows < 80) & (cols > 60) & (cols < 110)
    d = np.where(box, plane + 4.0, plane)
    rng = np.random.default_rng(0)
    d = d + rng.normal(0.0, 0.1, d.shape)
    d[rng.random(d.shape) < 0.05] = np.nan
    d[50:55, 70:75] = np.inf  # a hole inside the object is filled
    found = disparity_mask(d)
    # NaN pixels on the outline and the opening's rounded corners cost 1-2 % of the box
    assert found[50:55, 70:75].all()
    assert mask_scores(found, box).iou > 0.97 and mask_scores(found, box).precision == 1.0
    # 'far' (Otsu) cannot cut a tilted plane whose far rows overlap the box's disparities
    far = mask_scores(disparity_mask(d, background="far"), box)
    assert far.iou < 0.9
    flat = np.where(box, 30.0, 10.0)
    np.testing.assert_array_equal(disparity_mask(flat, background="far", open_radius=0), box)


def test_apply_mask_and_largest_component() -> None:
    img = np.full((10, 12, 3), 9, np.uint8)
    m = np.zeros((10, 12), bool)
    m[2:5, 2:5] = True
    m[7:9, 9:11] = True
    out = apply_mask(img, m)
    assert (out[m] == 9).all() and (out[~m] == 0).all()
    big = largest_component(m)
    assert big.sum() == 9 and big[3, 3]
    assert not largest_component(np.zeros((4, 4), bool)).any()


def test_errors() -> None:
    img = np.zeros((20, 20, 3), np.uint8)
    with pytest.raises(ValidationError, match="`seed` is empty"):
        grabcut_mask(img, np.zeros((20, 20), bool))
    with pytest.raises(ValidationError, match="whole image"):
        grabcut_mask(img, np.ones((20, 20), bool))
    with pytest.raises(ValidationError, match="shape"):
        grabcut_mask(img, np.ones((5, 5), bool))
    with pytest.raises(DegenerateGeometryError, match="only 0 valid disparities"):
        disparity_mask(np.full((10, 10), np.nan))
    with pytest.raises(DegenerateGeometryError, match="no foreground"):
        disparity_mask(np.full((10, 10), 5.0))
    with pytest.raises(ValidationError, match="background"):
        disparity_mask(np.ones((10, 10)), background="sky")
    with pytest.raises(ValidationError, match="threshold"):
        disparity_mask(np.ones((10, 10)), threshold=0.0)
    with pytest.raises(ValidationError, match=r"\(h, w\)"):
        disparity_mask(np.ones(10))
    with pytest.raises(ValidationError, match="`truth` is empty"):
        mask_scores(np.ones((3, 3), bool), np.zeros((3, 3), bool))
    with pytest.raises(ValidationError, match="boolean"):
        apply_mask(img, np.ones((20, 20)))
    with pytest.raises(ValidationError, match="dilate"):
        edge_mask(img, dilate=-1)
    with pytest.raises(ValidationError, match="Canny"):
        edge_mask(img, low=50, high=10)
