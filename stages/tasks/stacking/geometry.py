"""Box geometry of the task ``stacking``: faces, rotations and poses of YCB boxes.

A box is an asset's oriented bounding box (:class:`stages.tasks.ycb.YcbAsset`:
``box_half_extents_m``, and ``box_pos_m`` / ``box_quat_wxyz`` in the body (mesh) frame).
Rotations are box-to-world 3x3 matrices; lengths are metres, angles radians.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from stages.tasks.ycb import YcbAsset

FACES = ("flat", "side", "upright")  # which face is down: the largest, the middle, the smallest


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def face_matrix(rest_axis: int) -> np.ndarray:
    """Rotation taking box axis ``rest_axis`` to world z, ``rest_axis + 1`` to x, ``+ 2`` to y (cyclic: det +1)."""
    m = np.zeros((3, 3))
    for world, box in enumerate(((rest_axis + 1) % 3, (rest_axis + 2) % 3, rest_axis)):
        m[world, box] = 1.0
    return m


def rest_axis_of(asset: YcbAsset, face: str, min_stance_ratio: float = 0.0) -> int:
    """Box axis pointing up when the box stands on ``face`` (flat: the shortest axis up).

    A face whose shorter side is below ``min_stance_ratio`` times the height it gives is
    replaced by the flat one.
    """
    order = np.argsort(asset.box_half_extents_m, kind="stable")
    axis = int(order[FACES.index(face)])
    half = asset.box_half_extents_m
    footprint = min(half[(axis + 1) % 3], half[(axis + 2) % 3])
    return axis if footprint >= min_stance_ratio * half[axis] else int(order[0])


def box_rotation(yaw: float, rest_axis: int, roll: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """Box-to-world rotation: stand on the face, yaw about z, then tilt about world x, then world y."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    about_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    about_y = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    tilt = about_y @ about_x
    return tilt @ rot_z(yaw) @ face_matrix(rest_axis)


def face_half(asset: YcbAsset, rest_axis: int) -> np.ndarray:
    """Half extents (m) of the top (and bottom) face along the box's yaw direction and 90 degrees left of it."""
    h = asset.box_half_extents_m
    return np.array([h[(rest_axis + 1) % 3], h[(rest_axis + 2) % 3]])


def half_height(rotation: np.ndarray, half_extents: np.ndarray) -> float:
    """Half of a box's vertical extent (m) for a box-to-world ``rotation``."""
    return float(np.abs(rotation[2]) @ half_extents)


def quat_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a wxyz unit quaternion."""
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q_wxyz, dtype=float))
    return m.reshape(3, 3)


def body_pose(asset: YcbAsset, centre: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Body (mesh frame) pose ``[x, y, z, qw, qx, qy, qz]`` that puts the box at ``centre``, box-to-world ``rotation``."""
    r_body = rotation @ quat_matrix(asset.box_quat_wxyz).T
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r_body.ravel())
    return np.concatenate([centre - r_body @ asset.box_pos_m, quat])


def release_pose(asset: YcbAsset, rest_axis: int, top_centre: np.ndarray, top_yaw: float, stack_top_m: float,
                 offset_m: np.ndarray, yaw: float, roll: float, pitch: float, clearance_m: float) -> np.ndarray:
    """Body pose ``[x, y, z, qw, qx, qy, qz]`` of a box released above a stack (world frame, m).

    The box stands on the face of ``rest_axis``, yawed ``yaw`` from the top member's yaw
    ``top_yaw`` and tilted by ``roll`` then ``pitch``; its centre is ``offset_m`` from the top
    member's centre ``top_centre`` along the top member's yaw axes, its lowest corner
    ``clearance_m`` above ``stack_top_m``.
    """
    rotation = box_rotation(top_yaw + yaw, rest_axis, roll, pitch)
    centre = np.array(top_centre, dtype=float)
    centre[:2] += rot_z(top_yaw)[:2, :2] @ np.asarray(offset_m)
    centre[2] = stack_top_m + half_height(rotation, asset.box_half_extents_m) + clearance_m
    return body_pose(asset, centre, rotation)
