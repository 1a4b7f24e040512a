"""Analytic inverse kinematics of the UR5 (standard DH, ``hw_ur5_rtde.kinematics``).

The closed form has up to 8 branches (shoulder left/right × wrist up/down × elbow up/down);
it follows the standard derivation for the UR family (K. Hawkins, "Analytic Inverse Kinematics
for the Universal Robots UR-5/UR-10 Arms", 2013): θ1 from the wrist centre, θ5 and θ6 from the
flange orientation, θ3 and θ2 from the planar elbow, θ4 from what is left. Each branch is checked
by forward kinematics, joint angles are wrapped to the joint limits' nearest equivalent of a
reference configuration, and the chosen solution is the one closest to the current joints away
from singularities. Pure functions: no Drake systems.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from hw_ur5_rtde.kinematics import (DH_A_M, DH_ALPHA_RAD, DH_D_M, JOINT_POSITION_LIMIT_RAD,
                                    dh_frames, dh_transform)

# A branch whose forward kinematics misses the target by more than this is discarded.
FK_TOLERANCE_M = 1e-6
# |sin θ5| below this is the wrist singularity (θ6 and θ4 no longer separate).
WRIST_SINGULAR = 1e-3
# Minimum distances to the other two singularities: the wrist centre over the shoulder axis
# (m), and the elbow stretched or folded (|sin θ3|).
SHOULDER_SINGULAR_M = 0.02
ELBOW_SINGULAR = 0.05

# The weights of the joints' distance between configurations (the big joints move more mass).
BRANCH_WEIGHTS = np.array([3.0, 3.0, 2.0, 1.0, 1.0, 0.5])
# A target whose solution on the current joints' branch is within this weighted distance of them
# (a control tick along a line moves ~1e-3) is solved on that branch alone (``_nearby_branch``).
NEARBY_BRANCH = 0.07

UNREACHABLE = "unreachable"
SINGULAR = "singular"


@dataclass(frozen=True)
class IkResult:
    q: np.ndarray | None           # the chosen joint angles (rad), None when there is none
    reason: str                    # "" on success, else why there is no solution
    branches: int                  # how many valid branches there were (−1: not counted, the
    #                                target solved on the current branch: ``_nearby_branch``)


def _wrap_near(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Each angle shifted by multiples of 2π to be nearest its reference, kept in ±2π."""
    q = reference + (q - reference + np.pi) % (2 * np.pi) - np.pi
    q = np.where(q > JOINT_POSITION_LIMIT_RAD, q - 2 * np.pi, q)
    return np.where(q < -JOINT_POSITION_LIMIT_RAD, q + 2 * np.pi, q)


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    inverse = np.eye(4)
    inverse[:3, :3] = T[:3, :3].T
    inverse[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inverse


def _shoulder_angles(T: np.ndarray) -> tuple[float, float] | None:
    """The two θ1 of a flange pose (the wrist centre left or right of the shoulder), or None
    when the wrist centre is inside the shoulder's offset cylinder."""
    p05 = T @ np.array([0.0, 0.0, -DH_D_M[5], 1.0])
    r = np.hypot(p05[0], p05[1])
    if r < abs(DH_D_M[3]):
        return None
    psi = np.arctan2(p05[1], p05[0])
    phi = np.arccos(np.clip(DH_D_M[3] / r, -1.0, 1.0))
    return psi + phi + np.pi / 2, psi - phi + np.pi / 2


def _branch(T: np.ndarray, theta1: float, wrist: int, elbow: int) -> np.ndarray | None:
    """The solution with shoulder angle ``theta1``, θ5 of sign ``wrist`` and θ3 of sign
    ``elbow`` (±1), or None where that branch does not exist or misses the pose."""
    d1, _, _, d4, d5, d6 = DH_D_M
    a2, a3 = DH_A_M[1], DH_A_M[2]
    s1, c1 = np.sin(theta1), np.cos(theta1)
    cos5 = (T[0, 3] * s1 - T[1, 3] * c1 - d4) / d6
    if abs(cos5) > 1.0 + 1e-9:
        return None
    theta5 = wrist * np.arccos(np.clip(cos5, -1, 1))
    s5 = np.sin(theta5)
    if abs(s5) < 1e-12:
        theta6 = 0.0
    else:
        theta6 = np.arctan2((-T[0, 1] * s1 + T[1, 1] * c1) / s5,
                            (T[0, 0] * s1 - T[1, 0] * c1) / s5)
    T01 = dh_transform(theta1, d1, 0.0, DH_ALPHA_RAD[0])
    T45 = dh_transform(theta5, d5, 0.0, DH_ALPHA_RAD[4])
    T56 = dh_transform(theta6, d6, 0.0, DH_ALPHA_RAD[5])
    T14 = _rigid_inverse(T01) @ T @ _rigid_inverse(T45 @ T56)
    px, pz = T14[0, 3], T14[1, 3]
    reach = np.hypot(px, pz)
    cos3 = (reach**2 - a2**2 - a3**2) / (2 * a2 * a3)
    if abs(cos3) > 1.0 + 1e-9:
        return None
    theta3 = elbow * np.arccos(np.clip(cos3, -1, 1))
    theta2 = np.arctan2(-pz, -px) - np.arcsin(np.clip(-a3 * np.sin(theta3) / reach, -1, 1))
    T12 = dh_transform(theta2, 0.0, a2, DH_ALPHA_RAD[1])
    T23 = dh_transform(theta3, 0.0, a3, DH_ALPHA_RAD[2])
    T34 = _rigid_inverse(T12 @ T23) @ T14
    theta4 = np.arctan2(T34[1, 0], T34[0, 0])
    q = np.array([theta1, theta2, theta3, theta4, theta5, theta6])
    q = (q + np.pi) % (2 * np.pi) - np.pi
    X = dh_frames(q)[-1]
    if (np.linalg.norm(X[:3, 3] - T[:3, 3]) < FK_TOLERANCE_M
            and np.abs(X[:3, :3] - T[:3, :3]).max() < 1e-6):
        return q
    return None


def ik_branches(X_0E: RigidTransform) -> list[np.ndarray]:
    """All joint solutions (rad, each angle in (−π, π]) placing the flange at X_0E."""
    T = X_0E.GetAsMatrix4()
    shoulder = _shoulder_angles(T)
    if shoulder is None:
        return []
    solutions = []
    for theta1 in shoulder:
        for wrist in (1, -1):
            for elbow in (1, -1):
                q = _branch(T, theta1, wrist, elbow)
                if q is not None:
                    solutions.append(q)
    return solutions


def singularity_margin(q: np.ndarray) -> float:
    """How far from the UR's three singularities, as the smallest of: |sin θ5| / WRIST_SINGULAR,
    the wrist centre's distance from the shoulder axis / SHOULDER_SINGULAR_M and
    |sin θ3| / ELBOW_SINGULAR. Below 1 is too close."""
    wrist = dh_frames(q)[4][:3, 3]              # DH frame 4: the wrist centre
    return min(abs(np.sin(q[4])) / WRIST_SINGULAR, np.hypot(wrist[0], wrist[1]) /
               SHOULDER_SINGULAR_M, abs(np.sin(q[2])) / ELBOW_SINGULAR)


def _distance2(q: np.ndarray, q_current: np.ndarray) -> float:
    return float(np.sum(BRANCH_WEIGHTS * (q - q_current) ** 2))


def _angle_between(a: float, b: float) -> float:
    return abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def _nearby_branch(T: np.ndarray, q_current: np.ndarray) -> np.ndarray | None:
    """The solution on ``q_current``'s own branch when it is provably the one ``solve_ik``
    chooses, else None. It is when it lies within ``NEARBY_BRANCH`` of ``q_current``, away
    from singularities, and every other branch is farther by a bound that needs no solve: the
    other shoulder's θ1 alone, the flipped elbow's θ3 (−θ3), the flipped wrist's θ6 (+π)."""
    shoulder = _shoulder_angles(T)
    if shoulder is None:
        return None
    wrapped = (q_current + np.pi) % (2 * np.pi) - np.pi
    near, far = sorted(shoulder, key=lambda t: _angle_between(t, wrapped[0]))
    q = _branch(T, near, 1 if wrapped[4] >= 0 else -1, 1 if wrapped[2] >= 0 else -1)
    if q is None:
        return None
    q = _wrap_near(q, q_current)
    distance = np.sqrt(_distance2(q, q_current))
    if distance > NEARBY_BRANCH or singularity_margin(q) < 1.0:
        return None
    w = np.sqrt(BRANCH_WEIGHTS)
    others = (w[0] * _angle_between(far, wrapped[0]),
              w[2] * (_angle_between(-q[2], q[2]) - abs(q[2] - q_current[2])),
              w[5] * (np.pi - abs(q[5] - q_current[5])))
    return q if min(others) > distance else None


def solve_ik(X_0E: RigidTransform, q_current: np.ndarray) -> IkResult:
    """The branch nearest ``q_current`` (weighted towards the big joints, ``BRANCH_WEIGHTS``)
    that is within the joint limits and away from singularities. A target next to
    ``q_current`` (a control tick along a line) is solved on its own branch only."""
    q_current = np.asarray(q_current, float)
    nearby = _nearby_branch(X_0E.GetAsMatrix4(), q_current)
    if nearby is not None:
        return IkResult(nearby, "", -1)
    return solve_ik_all_branches(X_0E, q_current)


def solve_ik_all_branches(X_0E: RigidTransform, q_current: np.ndarray) -> IkResult:
    """``solve_ik`` by solving every branch and comparing them."""
    q_current = np.asarray(q_current, float)
    branches = [_wrap_near(q, q_current) for q in ik_branches(X_0E)]
    if not branches:
        return IkResult(None, UNREACHABLE, 0)
    usable = [q for q in branches if singularity_margin(q) >= 1.0]
    if not usable:
        return IkResult(None, SINGULAR, len(branches))
    best = min(usable, key=lambda q: _distance2(q, q_current))
    return IkResult(best, "", len(branches))
