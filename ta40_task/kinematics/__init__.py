"""TA-40 kinematics in pure NumPy: DH model, forward and analytic inverse kinematics, Jacobians.

Frames: ``base`` is DH frame 0 on the joint-1 axis; ``flange`` is DH frame 6, whose origin the
dissertation's end-point equations give; ``tool`` is ``flange @ robot.tool``. Units are metres and
radians.
"""

from ta40_task.kinematics.calibration import (
    CalibratedModel,
    Identification,
    IdentificationInputError,
    fk_with_errors,
    identification_jacobian,
    identify,
)
from ta40_task.kinematics.fk import fk, fk_frames, fk_tool
from ta40_task.kinematics.ik import (
    BRANCH_NAMES,
    EXACT_POS_TOL_M,
    EXACT_ROT_TOL_RAD,
    IKBranches,
    IKReason,
    IKSolution,
    ik,
    ik_all,
)
from ta40_task.kinematics.jacobian import (
    SingularityDistances,
    jacobian,
    manipulability,
    singularity_distances,
)
from ta40_task.kinematics.robot import TA40, RobotDescription
from ta40_task.kinematics.se3 import pose_error

__all__ = [
    "BRANCH_NAMES",
    "EXACT_POS_TOL_M",
    "EXACT_ROT_TOL_RAD",
    "TA40",
    "CalibratedModel",
    "IKBranches",
    "IKReason",
    "IKSolution",
    "Identification",
    "IdentificationInputError",
    "RobotDescription",
    "SingularityDistances",
    "fk",
    "fk_frames",
    "fk_tool",
    "fk_with_errors",
    "identification_jacobian",
    "identify",
    "ik",
    "ik_all",
    "jacobian",
    "manipulability",
    "pose_error",
    "singularity_distances",
]
