"""stereo: binocular stereo steps (seed 003).

Lens distortion compensation (:mod:`.undistort`), global colour normalisation (:mod:`.colour`,
eq. 4-6), background masks (:mod:`.masks`: the seed's Canny + morphology, disparity-based and
GrabCut foregrounds), rectification (:mod:`.rectify`), SGM disparity with derived parameters
(:mod:`.sgm`), unreliable-disparity detection (:mod:`.reliability`), refinement and hole
filling (:mod:`.refine`, eq. 8 and WLS / weighted median / FGS), reprojection
(:mod:`.reproject`, eq. 9-11 and the Q matrix, Middlebury ``doffs``).
"""

from meshwright.stereo.colour import colour_statistics, normalization_error, normalize_colours
from meshwright.stereo.masks import (
    MaskScores,
    disparity_mask,
    edge_mask,
    grabcut_mask,
    largest_component,
    mask_scores,
)
from meshwright.stereo.rectify import (
    RectifiedRig,
    StereoGeometry,
    board_rectification_check,
    epipolar_lines_image,
    rectify_pair,
    rectify_points,
    rectify_rig,
    vertical_disparity,
)
from meshwright.stereo.refine import (
    RefineResult,
    StereoDisparity,
    refine_disparity,
    seed_smoothing,
    stereo_disparity,
)
from meshwright.stereo.reliability import ReliabilityMasks, detect_unreliable, left_right_mask
from meshwright.stereo.reproject import (
    depth_from_disparity,
    disparity_from_depth,
    disparity_to_points,
    disparity_to_points_q,
)
from meshwright.stereo.sgm import (
    DisparityRange,
    SgmParams,
    SgmResult,
    compute_disparity,
    derive_sgm_params,
    estimate_disparity_range,
    seed_sgm_params,
)
from meshwright.stereo.undistort import undistort_image, undistort_pixels, undistorted_camera

__all__ = [
    "DisparityRange",
    "MaskScores",
    "RectifiedRig",
    "RefineResult",
    "ReliabilityMasks",
    "SgmParams",
    "SgmResult",
    "StereoDisparity",
    "StereoGeometry",
    "board_rectification_check",
    "colour_statistics",
    "compute_disparity",
    "depth_from_disparity",
    "derive_sgm_params",
    "detect_unreliable",
    "disparity_from_depth",
    "disparity_mask",
    "disparity_to_points",
    "disparity_to_points_q",
    "edge_mask",
    "epipolar_lines_image",
    "estimate_disparity_range",
    "grabcut_mask",
    "largest_component",
    "left_right_mask",
    "mask_scores",
    "normalization_error",
    "normalize_colours",
    "rectify_pair",
    "rectify_points",
    "rectify_rig",
    "refine_disparity",
    "seed_sgm_params",
    "seed_smoothing",
    "stereo_disparity",
    "undistort_image",
    "undistort_pixels",
    "undistorted_camera",
    "vertical_disparity",
]
