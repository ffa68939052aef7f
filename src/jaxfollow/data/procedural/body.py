"""The procedural body: stature and segment lengths per clip, and its forward kinematics with two-link leg IK.

Angles are in the body frame (x forward, y left, z up, origin on the ground
below the walker); the legs are solved from foot positions, so thigh and
shank keep their lengths exactly; the result is rotated by the heading and
moved to the ground point.  Bone lengths are constant within a clip.
"""

from __future__ import annotations

import numpy as np

from jaxfollow import skeleton as sk
from jaxfollow.data.rotations import axis_rotation


def _apply(rot, vec):
    """``rot (..., 3, 3)`` times ``vec (..., 3)`` (vec broadcast)."""
    rot, vec = np.asarray(rot), np.asarray(vec)
    return np.matmul(rot, vec[..., None])[..., 0]


def _vec(x, y, z):
    """Stack broadcastable components into ``(..., 3)``."""
    x, y, z = np.broadcast_arrays(x, y, z)
    return np.stack([x, y, z], axis=-1)



def draw_body(rng, style: float = 1.0) -> dict:
    """Stature and segment lengths of one person (fractions of stature ``H``), and their gait style.

    Proportions follow the usual anthropometric fractions of stature (ankle
    0.039 H, knee 0.285 H, hip joint 0.53 H, shoulder 0.82 H), scaled per
    group (legs, trunk, arms, widths) by a few percent.  ``style`` widens the
    ranges of the gait style about their centres (the same draws): step
    length at a given speed (``step_scale``, 0.93-1.07 at 1), half step width,
    lateral sway, arm swing and forward lean; 1 gives exactly the default bodies.
    """
    def span(lo, hi):
        if style == 1.0:
            return lo, hi
        c, h = (lo + hi) / 2, (hi - lo) / 2 * style
        return c - h, c + h

    H = float(np.clip(rng.normal(1.73, 0.09), 1.62, 1.95))
    g = np.clip(1.0 + 0.03 * rng.standard_normal(5), 0.94, 1.06)  # legs, trunk, arms, widths, head
    return dict(
        H=H,
        ankle_h=0.039 * H,
        shank=0.246 * H * g[0],
        thigh=0.245 * H * g[0] * (1.0 + 0.01 * rng.standard_normal()),
        hip_w=0.058 * H * g[3],  # root -> hip joint, lateral
        hip_d=0.020 * H,  # root above the hip joints
        spine=0.130 * H * g[1],
        chest=0.160 * H * g[1],
        neck_f=0.030 * H * g[4],  # thorax -> neck/nose: forward, up
        neck_u=0.075 * H * g[4],
        head_f=-0.030 * H * g[4],  # neck/nose -> head top: forward, up
        head_u=0.088 * H * g[4],
        sho_w=0.095 * H * g[3],  # thorax -> shoulder: lateral, down
        sho_d=0.020 * H,
        upper=0.170 * H * g[2],
        fore=0.145 * H * g[2],
        foot_w=0.045 * H * g[3] * max(rng.uniform(*span(0.85, 1.15)), 0.3),  # half step width
        step_scale=rng.uniform(*span(0.93, 1.07)),
        sway=max(rng.uniform(*span(0.018, 0.032)), 0.0),
        arm_gain=max(rng.uniform(*span(0.8, 1.2)), 0.0),
        lean0=rng.uniform(*span(0.0, 0.06)),
        chair_h=rng.uniform(0.42, 0.48),
        stagger_r=rng.uniform(-0.04, 0.06),
        stagger_l=rng.uniform(-0.04, 0.06),
    )


def _leg_ik(hip, ankle, thigh, shank, forward):
    """Two-link leg: knee and (reachable) ankle from hip and ankle target, body frame.

    An out-of-reach ankle is raised (heel lift) -- or, if even that cannot
    help, pulled along the hip-ankle line -- to 0.9995 of full extension.
    The knee bends towards ``forward``.  Thigh and shank lengths are exact.
    """
    reach = 0.9995 * (thigh + shank)[..., None]
    d = ankle - hip
    horiz = np.linalg.norm(d[..., :2], axis=-1, keepdims=True)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    raised_z = -np.sqrt(np.maximum(reach**2 - horiz**2, 0.0))
    too_far = dist > reach
    d = np.where(too_far & (horiz < reach), np.concatenate([d[..., :2], raised_z], -1), d)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(dist > reach, d * (reach / np.maximum(dist, 1e-9)), d)
    lo = (np.abs(thigh - shank) + 0.05 * shank)[..., None]
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(dist < lo, d * (lo / np.maximum(dist, 1e-9)), d)
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / dist
    l1, l2 = thigh[..., None], shank[..., None]
    cos_a = np.clip((l1**2 + dist**2 - l2**2) / (2.0 * l1 * dist), -1.0, 1.0)
    nrm = forward - np.sum(forward * u, -1, keepdims=True) * u
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-9)
    knee = hip + l1 * (cos_a * u + np.sqrt(1.0 - cos_a**2) * nrm)
    return knee, hip + d


def body_model(body, gx, gy, psi, phase, v, D, beta, a, feet, sig) -> np.ndarray:
    """Forward kinematics for all clips and output frames: ``(N, T, 17, 3)``.

    Angles (radians) in the body frame (x forward, y left, z up, origin on
    the ground below the walker); the result is rotated by the heading
    ``psi`` and moved to the ground point ``(gx, gy)``.
    """
    col = lambda key: body[key][:, None]  # noqa: E731
    H = col("H")
    two_pi_p = 2.0 * np.pi * phase
    cos_p, sin_p = np.cos(two_pi_p), np.sin(two_pi_p)
    seat_z, seat_x = sig["sz"], sig["sx"]
    upright = 1.0 - seat_z
    # standing fidget weight: not walking and not seated
    w_still = (1.0 - a) * upright * sig["f_amp"]
    w_head = (1.0 - 0.7 * a) * sig["f_amp"]

    # ---- pelvis (root) in the body frame
    leg = col("thigh") + col("shank")
    x_front = 0.42 * beta * D
    z_mid = (0.985 * a + 0.997 * (1.0 - a)) * leg
    z_hs = np.sqrt(np.maximum((0.9995 * leg) ** 2 - x_front**2, 0.0))
    bob = np.clip(z_mid - z_hs, 0.012, 0.06) * a
    hip_joint_z = col("ankle_h") + z_mid - bob * (0.5 + 0.5 * np.cos(2.0 * two_pi_p))
    sway_y = -col("sway") * a * sin_p + 0.035 * w_still * sig["f_sway_y"]
    hip_joint_z = hip_joint_z - 0.15 * np.abs(0.035 * w_still * sig["f_sway_y"])
    sway_x = 0.012 * w_still * sig["f_sway_x"]
    # seated: hip behind the feet on the chair
    chair_hip_z = col("chair_h") + 0.05 * H
    knee_x = 0.04 * H
    knee_z = col("ankle_h") + np.sqrt(col("shank") ** 2 - knee_x**2)
    dzk = np.minimum(np.abs(chair_hip_z - knee_z), 0.9 * col("thigh"))
    seat_hip_x = knee_x - np.sqrt(col("thigh") ** 2 - dzk**2)
    pel_x = sway_x * (1.0 - seat_x) + seat_hip_x * seat_x
    pel_y = sway_y * upright
    pel_z = hip_joint_z * (1.0 - seat_z) + chair_hip_z * seat_z + col("hip_d")
    root = _vec(pel_x, pel_y, pel_z)

    # ---- angles
    rho = (0.06 + 0.04 * v) * a * cos_p + 0.08 * w_still * sig["f_rho"]  # pelvis yaw
    twist = -(0.10 + 0.05 * v) * a * cos_p + 0.12 * w_still * sig["f_twist"]  # thorax vs pelvis
    lean = (0.03 + 0.035 * v) * a + col("lean0") + sig["lean"] - 0.06 * seat_z * (1.0 - sig["reach"])
    roll = 0.03 * a * sin_p + 0.03 * w_still * sig["f_roll"]
    head_yaw = 0.45 * w_head * sig["f_head_yaw"]
    head_pitch = -0.6 * lean + 0.05 + 0.08 * w_head * sig["f_head_pitch"]
    arm_amp = (0.12 + 0.22 * v) * a * col("arm_gain")
    seated_arm = seat_z * (1.0 - sig["reach"])
    arm_rest = 0.04 + 0.12 * w_still * np.array([sig["f_arm_r"], sig["f_arm_l"]])
    arm_flex_r = -arm_amp * cos_p + arm_rest[0] + 0.6 * seated_arm + 0.5 * sig["reach"]
    arm_flex_l = arm_amp * cos_p + arm_rest[1] + 0.6 * seated_arm + 0.5 * sig["reach"]
    base_elb = 0.15 + 0.15 * v * a
    gesture = 0.25 * w_still * np.abs(np.array([sig["f_elb_r"], sig["f_elb_l"]]))
    elb_r = base_elb + 0.25 * np.maximum(arm_flex_r, 0.0) + gesture[0] + 0.5 * seated_arm
    elb_l = base_elb + 0.25 * np.maximum(arm_flex_l, 0.0) + gesture[1] + 0.5 * seated_arm
    abd = 0.10 + 0.04 * seated_arm

    # ---- rotations
    r_pelvis = axis_rotation(2, rho)
    r_low = axis_rotation(2, rho + 0.5 * twist) @ axis_rotation(1, 0.5 * lean) @ axis_rotation(0, 0.5 * roll)
    r_up = axis_rotation(2, rho + twist) @ axis_rotation(1, lean) @ axis_rotation(0, roll)
    r_head = r_up @ axis_rotation(2, head_yaw) @ axis_rotation(1, head_pitch)

    zeros = np.zeros_like(H)
    j = {}
    j[sk.HIP] = root
    j[sk.RIGHT_HIP] = root + _apply(r_pelvis, _vec(zeros, -col("hip_w"), -col("hip_d")))
    j[sk.LEFT_HIP] = root + _apply(r_pelvis, _vec(zeros, col("hip_w"), -col("hip_d")))
    j[sk.SPINE] = root + _apply(r_low, _vec(zeros, zeros, col("spine")))
    j[sk.THORAX] = j[sk.SPINE] + _apply(r_up, _vec(zeros, zeros, col("chest")))
    j[sk.NECK] = j[sk.THORAX] + _apply(r_head, _vec(col("neck_f"), zeros, col("neck_u")))
    j[sk.HEAD] = j[sk.NECK] + _apply(r_head, _vec(col("head_f"), zeros, col("head_u")))
    for sign, sh, el, wr, flex, elb in (
        (1.0, sk.LEFT_SHOULDER, sk.LEFT_ELBOW, sk.LEFT_WRIST, arm_flex_l, elb_l),
        (-1.0, sk.RIGHT_SHOULDER, sk.RIGHT_ELBOW, sk.RIGHT_WRIST, arm_flex_r, elb_r),
    ):
        j[sh] = j[sk.THORAX] + _apply(r_up, _vec(zeros, sign * col("sho_w"), -col("sho_d")))
        r_ua = r_up @ axis_rotation(0, sign * abd) @ axis_rotation(1, -flex)
        j[el] = j[sh] + _apply(r_ua, _vec(zeros, zeros, -col("upper")))
        r_fa = r_ua @ axis_rotation(1, -elb)
        j[wr] = j[el] + _apply(r_fa, _vec(zeros, zeros, -col("fore")))

    # ---- legs: feet from world to body frame, then IK
    c, s = np.cos(psi), np.sin(psi)
    forward = _vec(np.cos(rho), np.sin(rho), zeros)
    for hip_j, knee_j, foot_j, side in (
        (sk.RIGHT_HIP, sk.RIGHT_KNEE, sk.RIGHT_FOOT, "r"),
        (sk.LEFT_HIP, sk.LEFT_KNEE, sk.LEFT_FOOT, "l"),
    ):
        fx, fy, fz = feet[side]
        dx, dy = fx - gx, fy - gy
        target = _vec(c * dx + s * dy, -s * dx + c * dy, fz)
        knee, ankle = _leg_ik(j[hip_j], target, col("thigh") * np.ones_like(fz), col("shank") * np.ones_like(fz), forward)
        j[knee_j], j[foot_j] = knee, ankle

    local = np.stack([j[i] for i in range(sk.NUM_JOINTS)], axis=-2)  # (N, T, 17, 3)
    c, s = c[..., None], s[..., None]  # heading rotation about z, then the ground point
    lx, ly = local[..., 0], local[..., 1]
    return np.stack([c * lx - s * ly + gx[..., None], s * lx + c * ly + gy[..., None], local[..., 2]], -1)
