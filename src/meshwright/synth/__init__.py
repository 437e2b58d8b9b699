"""synth: deterministic ground-truth scenes and the sensor data the pipelines consume.

Every generator is a pure function of its arguments; randomness comes only from ``seed``
keywords (numpy ``default_rng``). World frame: metres, z up, ground at z = 0. Cameras are
:class:`meshwright.core.camera.Camera` (OpenCV convention, Brown distortion).

- Scenes (:mod:`.scene`): :class:`Scene` of :class:`Ground`, :class:`FaceRelief`,
  :class:`Sphere`, :class:`Box` parts with procedural albedo; presets :func:`default_scene`,
  :func:`face_scene`, :func:`sphere_scene`, :func:`plane_scene`; ground truth
  ``scene.mesh()``, ``scene.sample_surface()``, ``scene.albedo()``.
- Rendering (:mod:`.render`, :mod:`.raycast`): :func:`render` gives a :class:`Rendering`
  (image, depth, points, normals, labels, albedo); :func:`cast_rays`, :func:`visible_in_camera`.
- Cameras (:mod:`.viewpoints`): :func:`intrinsics`, :func:`look_at`, :func:`view_from`,
  :func:`orbit_cameras`, :class:`StereoRig`, :func:`stereo_rig`.
- Calibration (:mod:`.chessboard`): :func:`chessboard_views`, :func:`stereo_chessboard_views`.
- Stereo (:mod:`.stereo`): :func:`stereo_pair`, :func:`rectified_stereo_pair`.
- RGB-D (:mod:`.rgbd`): :func:`rgbd_sequence` with :class:`KinectNoise`.
- Laser line scanning (:mod:`.laser`): :func:`laser_scan`, :func:`laser_sensor`.
- Photos with control points (:mod:`.photos`): :func:`photo_set`.
"""

from meshwright.synth.chessboard import (
    Chessboard,
    ChessboardViews,
    StereoChessboardViews,
    chessboard_poses,
    chessboard_views,
    default_calibration_camera,
    default_stereo_rig,
    render_chessboard,
    stereo_chessboard_views,
)
from meshwright.synth.face import FaceRelief
from meshwright.synth.laser import (
    LaserPlane,
    LaserScan,
    LaserSensor,
    StageMotion,
    laser_scan,
    laser_sensor,
    sweep_motion,
)
from meshwright.synth.parts import Box, Ground, Sphere
from meshwright.synth.photos import PhotoSet, default_photo_cameras, photo_set
from meshwright.synth.raycast import RayHits, cast_rays, visible_from, visible_in_camera
from meshwright.synth.render import (
    Lighting,
    Rendering,
    camera_rays,
    expose,
    linearize,
    pixel_grid,
    render,
    shading,
)
from meshwright.synth.rgbd import (
    KinectNoise,
    RGBDSequence,
    apply_depth_noise,
    default_rgbd_cameras,
    kinect_camera,
    rgbd_sequence,
)
from meshwright.synth.scene import (
    Scene,
    default_scene,
    face_scene,
    plane_scene,
    sphere_scene,
)
from meshwright.synth.stereo import (
    StereoPair,
    default_stereo_view,
    rectified_rig,
    rectified_stereo_pair,
    stereo_pair,
)
from meshwright.synth.viewpoints import (
    StereoRig,
    intrinsics,
    look_at,
    look_at_rotation,
    orbit_cameras,
    stereo_rig,
    view_from,
)

__all__ = [
    "Box",
    "Chessboard",
    "ChessboardViews",
    "FaceRelief",
    "Ground",
    "KinectNoise",
    "LaserPlane",
    "LaserScan",
    "LaserSensor",
    "Lighting",
    "PhotoSet",
    "RGBDSequence",
    "RayHits",
    "Rendering",
    "Scene",
    "Sphere",
    "StageMotion",
    "StereoChessboardViews",
    "StereoPair",
    "StereoRig",
    "apply_depth_noise",
    "camera_rays",
    "cast_rays",
    "chessboard_poses",
    "chessboard_views",
    "default_calibration_camera",
    "default_photo_cameras",
    "default_rgbd_cameras",
    "default_scene",
    "default_stereo_rig",
    "default_stereo_view",
    "expose",
    "face_scene",
    "intrinsics",
    "kinect_camera",
    "laser_scan",
    "laser_sensor",
    "linearize",
    "look_at",
    "look_at_rotation",
    "orbit_cameras",
    "photo_set",
    "pixel_grid",
    "plane_scene",
    "rectified_rig",
    "rectified_stereo_pair",
    "render",
    "render_chessboard",
    "rgbd_sequence",
    "shading",
    "sphere_scene",
    "stereo_chessboard_views",
    "stereo_pair",
    "stereo_rig",
    "sweep_motion",
    "view_from",
    "visible_from",
    "visible_in_camera",
]
