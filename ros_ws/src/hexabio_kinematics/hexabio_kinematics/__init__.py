"""hexabio_kinematics: rig description, kinematics and stiffness of the Gough-Stewart rig.

Pure Python (numpy, scipy, pinocchio, numba): nothing here imports rclpy.
"""
from hexabio_kinematics.kinematics import (
                         forward_kinematics,
                         forward_kinematics_batch,
                         inverse_kinematics,
                         inverse_kinematics_batch,
                         jacobian,
                         KinematicsError,
                         leg_forces_from_wrench,
                         workspace_check,
                         workspace_check_batch,
                         WorkspaceReport,
                         wrench_from_leg_forces,
)
from hexabio_kinematics.rig import (
                         default_rig,
                         default_rig_path,
                         load_rig,
                         Rig,
                         rig_from_dict,
                         RigError,
)
from hexabio_kinematics.stiffness import (
                         axis_stiffness,
                         compliance_breakdown,
                         system_compliance,
                         system_stiffness,
)
from hexabio_kinematics.transforms import (
                         force_transform,
                         motion_transform,
                         pose_from_xyzrpy,
                         poses_from_xyzrpy,
                         shift_twist,
                         shift_wrench,
                         transform_twist,
                         transform_wrench,
                         xyzrpy_from_pose,
                         xyzrpy_from_poses,
)

__all__ = [
    'axis_stiffness', 'compliance_breakdown', 'default_rig', 'default_rig_path',
    'force_transform', 'forward_kinematics', 'forward_kinematics_batch', 'inverse_kinematics',
    'inverse_kinematics_batch', 'jacobian', 'KinematicsError', 'leg_forces_from_wrench',
    'load_rig', 'motion_transform', 'pose_from_xyzrpy', 'poses_from_xyzrpy', 'Rig',
    'rig_from_dict', 'RigError', 'shift_twist', 'shift_wrench', 'system_compliance',
    'system_stiffness', 'transform_twist', 'transform_wrench', 'workspace_check',
    'workspace_check_batch', 'WorkspaceReport', 'wrench_from_leg_forces', 'xyzrpy_from_pose',
    'xyzrpy_from_poses',
]
