"""Pose and delta features, the update p(i+1) = p(i) + delta and the intention tokens, in torch.

Batched, differentiable, float32; the same contract as `wasm/src/features.rs` (layout in `models/FORMAT.md`).
Positions and velocities are never integrated: they are recomputed from the rotations by forward kinematics.
"""

import math

import torch

JOINT_COUNT = 22
ROT6D = 6
POSE_HEIGHT = 0
POSE_ROT6D = 1
POSE_POSITIONS = POSE_ROT6D + JOINT_COUNT * ROT6D  # 133
POSE_VELOCITIES = POSE_POSITIONS + JOINT_COUNT * 3  # 199
POSE_DIM = POSE_VELOCITIES + JOINT_COUNT * 3  # 265
DELTA_ROOT_XY = 0
DELTA_YAW = 2
DELTA_HEIGHT = 3
DELTA_ROT6D = 4
DELTA_DIM = DELTA_ROT6D + JOINT_COUNT * ROT6D  # 136
RGF_DIM = POSE_POSITIONS  # f = p[0:133]
FEATURE_LAYOUT_VERSION = 1

JOINT_NAMES = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
]  # fmt: skip
# Copied from wasm/src/skeleton.rs (a test parses that file and compares).
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
_TOES = (0.1010, 0.0, -0.0600)
REST_OFFSETS_M = [
    (0.0, 0.0, 0.0), (0.0, 0.0647, -0.0219), (0.0, -0.0647, -0.0219), (0.0, 0.0, 0.1574),
    (0.0, 0.0, -0.3908), (0.0, 0.0, -0.3908), (0.0, 0.0, 0.0898), (0.0, 0.0, -0.4099),
    (0.0, 0.0, -0.4099), (0.0, 0.0, 0.0655), _TOES, _TOES, (0.0, 0.0, 0.0983), (0.0, 0.0498, 0.0644),
    (0.0, -0.0498, 0.0644), (0.0, 0.0, 0.0646), (0.0, 0.0535, 0.0), (0.0, -0.0535, 0.0),
    (0.0, 0.2433, 0.0), (0.0, -0.2433, 0.0), (0.0, 0.2229, 0.0), (0.0, -0.2229, 0.0),
]  # fmt: skip
# Intention token order: the six controllable joints, then the orientation token.
CONTROLLABLE_JOINTS = [0, 7, 8, 15, 20, 21]
INTENTION_TOKENS = 7
FOOT_JOINTS = [7, 8, 10, 11]


def rest_offsets(device=None) -> torch.Tensor:
    return torch.tensor(REST_OFFSETS_M, dtype=torch.float32, device=device)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wraps to [-pi, pi) (torch.remainder with a positive divisor is Rust's rem_euclid)."""
    return torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def rz(yaw: torch.Tensor) -> torch.Tensor:
    """Rotation matrices about +Z, [..., 3, 3]."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([c, -s, z, s, c, z, z, z, o], dim=-1).reshape(*yaw.shape, 3, 3)


def rotate_z(yaw: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rz(yaw) applied to vectors v [..., 3]; yaw broadcasts over v's leading dimensions."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y = v[..., 0], v[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y, v[..., 2]], dim=-1)


def rot6d_from_matrix(m: torch.Tensor) -> torch.Tensor:
    """6D = first column then second column: [m00, m10, m20, m01, m11, m21]."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def matrix_from_rot6d(r6: torch.Tensor) -> torch.Tensor:
    """Gram–Schmidt: a = normalize(c1), b = normalize(c2 − (a·c2)a), c = a × b; degenerate -> identity.

    Returns matrices [..., 3, 3] with columns a, b, c (their 6D is the re-orthonormalised 6D).
    """
    c1, c2 = r6[..., 0:3], r6[..., 3:6]
    n1 = torch.linalg.vector_norm(c1, dim=-1, keepdim=True)
    a = c1 / n1.clamp_min(1e-30)
    b_raw = c2 - a * (a * c2).sum(-1, keepdim=True)
    n2 = torch.linalg.vector_norm(b_raw, dim=-1, keepdim=True)
    b = b_raw / n2.clamp_min(1e-30)
    ok = (n1 > 0) & (n2 > 0) & torch.isfinite(a).all(-1, keepdim=True) & torch.isfinite(b).all(-1, keepdim=True)
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=r6.dtype, device=r6.device).expand_as(a)
    ey = torch.tensor([0.0, 1.0, 0.0], dtype=r6.dtype, device=r6.device).expand_as(b)
    a = torch.where(ok, a, ex)
    b = torch.where(ok, b, ey)
    c = torch.linalg.cross(a, b, dim=-1)
    return torch.stack([a, b, c], dim=-1)


def heading_yaw(world_from_pelvis: torch.Tensor) -> torch.Tensor:
    """Yaw of the pelvis forward axis (+X) on the floor; up axis (+Z) fallback, negated when forward points up."""
    fx, fy, fz = world_from_pelvis[..., 0, 0], world_from_pelvis[..., 1, 0], world_from_pelvis[..., 2, 0]
    ux, uy = world_from_pelvis[..., 0, 2], world_from_pelvis[..., 1, 2]
    sign = torch.where(fz > 0, -torch.ones_like(fz), torch.ones_like(fz))
    fallback = torch.atan2(sign * uy, sign * ux)
    return torch.where(fx * fx + fy * fy > 1e-8, torch.atan2(fy, fx), fallback)


def forward_kinematics(world_from_pelvis: torch.Tensor, local: torch.Tensor, pelvis: torch.Tensor) -> torch.Tensor:
    """World joint positions [..., 22, 3] from the pelvis world rotation, local rotations [..., 22, 3, 3]
    (joint 0 ignored) and the pelvis world position [..., 3]."""
    offsets = rest_offsets(pelvis.device)
    rot = [world_from_pelvis]
    pos = [pelvis]
    for j in range(1, JOINT_COUNT):
        p = PARENTS[j]
        pos.append(pos[p] + (rot[p] @ offsets[j].unsqueeze(-1)).squeeze(-1))
        rot.append(rot[p] @ local[..., j, :, :])
    return torch.stack(pos, dim=-2)


def world_positions(pose: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
    """World joint positions [..., 22, 3] from the heading-frame positions in p and the root (x, y, yaw)."""
    local = pose[..., POSE_POSITIONS:POSE_VELOCITIES].reshape(*pose.shape[:-1], JOINT_COUNT, 3)
    world = rotate_z(root[..., 2:3], local)
    origin = torch.stack([root[..., 0], root[..., 1], torch.zeros_like(root[..., 0])], dim=-1)
    return world + origin.unsqueeze(-2)


def _pose_from_parts(height, r6_all, yaw, xy, positions, previous_positions, fps):
    """Assembles p from height, the 22 6Ds (pelvis = tilt), and world positions of this and the previous frame."""
    origin = torch.cat([xy, torch.zeros_like(xy[..., :1])], dim=-1).unsqueeze(-2)
    y = yaw.unsqueeze(-1)
    pos_h = rotate_z(-y, positions - origin)
    vel_h = rotate_z(-y, (positions - previous_positions) * fps)
    lead = height.shape
    return torch.cat(
        [height.unsqueeze(-1), r6_all.reshape(*lead, -1), pos_h.reshape(*lead, -1), vel_h.reshape(*lead, -1)], dim=-1
    )


def apply_delta(pose: torch.Tensor, root: torch.Tensor, delta: torch.Tensor, fps: float = 30.0):
    """The update of FORMAT.md: returns (pose', root', world positions'). pose [B,265], root [B,3], delta [B,136]."""
    delta = torch.where(torch.isfinite(delta), delta, torch.zeros_like(delta))
    previous_positions = world_positions(pose, root)
    yaw = root[..., 2]
    step = delta[..., DELTA_ROOT_XY : DELTA_ROOT_XY + 2]
    c, s = torch.cos(yaw), torch.sin(yaw)
    xy = root[..., 0:2] + torch.stack([c * step[..., 0] - s * step[..., 1], s * step[..., 0] + c * step[..., 1]], -1)
    yaw1 = wrap_angle(yaw + delta[..., DELTA_YAW])
    height = pose[..., POSE_HEIGHT] + delta[..., DELTA_HEIGHT]
    r6 = (pose[..., POSE_ROT6D:POSE_POSITIONS] + delta[..., DELTA_ROT6D:]).reshape(*pose.shape[:-1], JOINT_COUNT, 6)
    local = matrix_from_rot6d(r6)
    # Re-split the pelvis rotation so its tilt keeps zero yaw, as in the training data.
    world_from_pelvis = rz(yaw1) @ local[..., 0, :, :]
    yaw2 = heading_yaw(world_from_pelvis)
    tilt = rz(-yaw2) @ world_from_pelvis
    r6_all = torch.cat([rot6d_from_matrix(tilt).unsqueeze(-2), rot6d_from_matrix(local[..., 1:, :, :])], dim=-2)
    pelvis = torch.cat([xy, height.unsqueeze(-1)], dim=-1)
    positions = forward_kinematics(world_from_pelvis, local, pelvis)
    pose1 = _pose_from_parts(height, r6_all, yaw2, xy, positions, previous_positions, fps)
    root1 = torch.cat([xy, yaw2.unsqueeze(-1)], dim=-1)
    return pose1, root1, positions


def states_from_rotations(local: torch.Tensor, pelvis: torch.Tensor, fps: float = 30.0):
    """Pose states of a clip from local rotation matrices [T,22,3,3] (joint 0 = pelvis in the world) and pelvis
    world positions [T,3]. Returns (poses [T,265], roots [T,3], world positions [T,22,3]); frame 0 has zero
    velocity (dataset rows start at frame 1)."""
    yaw = heading_yaw(local[:, 0])
    tilt = rz(-yaw) @ local[:, 0]
    r6_all = torch.cat([rot6d_from_matrix(tilt).unsqueeze(1), rot6d_from_matrix(local[:, 1:])], dim=1)
    positions = forward_kinematics(local[:, 0], local, pelvis)
    previous = torch.cat([positions[:1], positions[:-1]], dim=0)
    poses = _pose_from_parts(pelvis[:, 2], r6_all, yaw, pelvis[:, :2], positions, previous, fps)
    roots = torch.cat([pelvis[:, :2], yaw.unsqueeze(-1)], dim=-1)
    return poses, roots, positions


def delta_between(pose0, root0, pose1, root1) -> torch.Tensor:
    """The delta taking state 0 to state 1 (the training target)."""
    step = root1[..., 0:2] - root0[..., 0:2]
    c, s = torch.cos(root0[..., 2]), torch.sin(root0[..., 2])
    local_step = torch.stack([c * step[..., 0] + s * step[..., 1], -s * step[..., 0] + c * step[..., 1]], -1)
    dyaw = wrap_angle(root1[..., 2] - root0[..., 2]).unsqueeze(-1)
    dh = (pose1[..., POSE_HEIGHT] - pose0[..., POSE_HEIGHT]).unsqueeze(-1)
    dr = pose1[..., POSE_ROT6D:POSE_POSITIONS] - pose0[..., POSE_ROT6D:POSE_POSITIONS]
    return torch.cat([local_step, dyaw, dh, dr], dim=-1)


def intention(
    positions: torch.Tensor,
    root: torch.Tensor,
    goals: torch.Tensor,
    goal_mask: torch.Tensor,
    heading: torch.Tensor | None = None,
    heading_mask: torch.Tensor | None = None,
):
    """Intention tokens [B,7,3] and mask [B,7] (float 0/1).

    positions: world joint positions [B,22,3]; root [B,3]; goals: world goals of the 6 controllable joints
    [B,6,3]; goal_mask [B,6] (0/1); heading: optional explicit desired heading yaw in the world [B] with
    heading_mask [B] (0/1), which takes precedence over the direction toward the goals.
    """
    yaw = root[..., 2]
    x = positions[..., CONTROLLABLE_JOINTS, :]
    v = rotate_z(-yaw.unsqueeze(-1), goals - x)
    d = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
    feat = v / d.clamp_min(1e-6) * (1.0 - torch.exp(-d))
    m = goal_mask.to(v.dtype)
    joint_tok = torch.where(d < 1e-6, torch.zeros_like(feat), feat) * m.unsqueeze(-1)
    # Orientation: toward the mean XY of the active goals, in the heading frame.
    count = m.sum(-1, keepdim=True)
    mean_xy = (goals[..., :2] * m.unsqueeze(-1)).sum(-2) / count.clamp_min(1.0)
    to_goal = mean_xy - root[..., 0:2]
    dist = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
    world_dir = to_goal / dist.clamp_min(1e-12)
    active = ((count > 0) & (dist > 1e-3)).to(v.dtype).squeeze(-1)
    if heading is not None:
        hm = heading_mask.to(v.dtype)
        world_dir = torch.where(
            hm.unsqueeze(-1) > 0, torch.stack([torch.cos(heading), torch.sin(heading)], -1), world_dir
        )
        active = torch.maximum(active, hm)
    c, s = torch.cos(yaw), torch.sin(yaw)
    ux = c * world_dir[..., 0] + s * world_dir[..., 1]
    uy = -s * world_dir[..., 0] + c * world_dir[..., 1]
    orient = torch.stack([ux - 1.0, uy, torch.zeros_like(ux)], -1) * active.unsqueeze(-1)
    tokens = torch.cat([joint_tok, orient.unsqueeze(-2)], dim=-2)
    mask = torch.cat([m, active.unsqueeze(-1)], dim=-1)
    return tokens, mask
