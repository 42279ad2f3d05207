"""ChArUco calibration of the wrist stereo rig: the board, corner detection, stereo intrinsics
and extrinsics, and the hand-eye transform (eye-in-hand).

This is what a team does on deck or in the test tank: show the cameras a ChArUco board from many
poses, calibrate each camera and the stereo pair from the corners, then bolt the board to the
vehicle (fixed relative to the arm base), move the arm through a set of poses, and solve
``A X = X B`` from the joint encoders (forward kinematics of the nominal model) and the board pose
seen by the left camera.

Frames:
    board: The ChArUco board, OpenCV's convention: origin at the outer top-left corner of the
        chessboard as printed (``board_image``), x along the columns, y down the rows, z into the
        board. Metres.
    face: The printed face, as the simulator's textured plates use it: origin at the image centre,
        x right, y up (towards image row 0), z out of the face (towards the viewer).
    left, right: The cameras, OpenCV axes (x right, y down, z forward).
    base, flange: DH frames 0 and 6 of the arm.

Pixels follow OpenCV: the centre of the top-left pixel is (0, 0).

The package, by job: ``board`` (the board, its image, detection, its pose in one view, and the
package's errors), ``stereo`` (single-camera and stereo calibration and their results) and
``handeye`` (hand-eye calibration, its refinement and residuals, the board in the base). The
rigid-transform arithmetic they use lives in :mod:`ta40_task.kinematics.se3`.
"""

from ta40_task.vision.calibration.board import (
    MIN_CORNERS_PER_VIEW,
    ArucoDictionary,
    CalibrationFailedError,
    CalibrationInputError,
    CharucoBoardSpec,
    CharucoDetection,
    board_image,
    board_pose,
    detect_charuco,
)
from ta40_task.vision.calibration.handeye import (
    MIN_HAND_EYE_POSES,
    HandEyeMethod,
    HandEyeRefinement,
    board_in_base,
    calibrate_hand_eye,
    calibrate_hand_eye_all,
    hand_eye_reprojection_rms_px,
    refine_hand_eye,
)
from ta40_task.vision.calibration.stereo import (
    MIN_VIEWS,
    CameraCalibrationResult,
    DistortionModel,
    OutlierRejection,
    StereoRefinement,
    StereoResult,
    calibrate_camera,
    calibrate_stereo,
    stereo_yaw_rad,
)

__all__ = [
    "MIN_CORNERS_PER_VIEW",
    "MIN_HAND_EYE_POSES",
    "MIN_VIEWS",
    "ArucoDictionary",
    "CalibrationFailedError",
    "CalibrationInputError",
    "CameraCalibrationResult",
    "CharucoBoardSpec",
    "CharucoDetection",
    "DistortionModel",
    "HandEyeMethod",
    "HandEyeRefinement",
    "OutlierRejection",
    "StereoRefinement",
    "StereoResult",
    "board_image",
    "board_in_base",
    "board_pose",
    "calibrate_camera",
    "calibrate_hand_eye",
    "calibrate_hand_eye_all",
    "calibrate_stereo",
    "detect_charuco",
    "hand_eye_reprojection_rms_px",
    "refine_hand_eye",
    "stereo_yaw_rad",
]
