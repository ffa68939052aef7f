"""Rig joints -> the 17 jaxfollow joints (:data:`skeleton.JOINT_NAMES`), and rig family detection.

Every jaxfollow joint has an ordered list of rig names (:data:`JOINT_ALIASES`);
rig names are compared after :func:`normalize_joint_name` (lower case,
namespace such as ``mixamorig:`` dropped, non-alphanumerics and common rig
prefixes such as ``CC_Base_``, ``Bip01`` removed), and the first alias present
in the rig wins.  Side names are generated for ``left``/``l`` as prefix or
suffix (``LeftUpLeg``, ``L_Thigh``, ``UpperLeg_L``).  Joints a rig lacks are
derived (:func:`map_positions`, documented there).  A user ``mapping``
overrides.  Rigs recognised without one: the CMU cgspeed (``LeftUpLeg``),
cgspeed Daz-friendly (``lThigh``, ``lShldr``), 3dsMax (``LeftHip``)
conversions, iClone ``CC_Base_``, Mixamo, Unity names (:func:`rig_name` tells
them apart).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Mapping, Sequence

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.bvh.kinematics import fk_with_rotations
from jaxfollow.data.bvh.parse import BvhSkeleton


#: Human3.6M neck/nose -> head length over the leg (hip -> knee -> ankle)
#: length: 115.0 / (442.9 + 454.2) mm (subject S1 bone lengths).
HEAD_TO_LEG: float = 0.128

#: Prefixes removed from normalised rig names (after the namespace is dropped).
_RIG_PREFIXES: tuple[str, ...] = ("mixamorig", "ccbase", "bip001", "bip01", "def")

_SIDE_TOKENS = {"left": ("left", "l"), "right": ("right", "r")}

#: Side-less base names per limb joint, in priority order (first present wins).
#: ``arm`` comes before ``shoulder`` because in Mixamo / CMU-cgspeed / Unity rigs
#: ``LeftShoulder``/``Shoulder_L`` is the clavicle and ``LeftArm``/``UpperArm_L``
#: the shoulder joint, while the CMU 3dsMax rig (``LeftCollar`` clavicle) has
#: ``LeftShoulder`` as the shoulder joint and no ``LeftArm``.  The CMU cgspeed
#: Daz-friendly rig (``hip abdomen chest neck head``, ``lCollar lShldr lForeArm
#: lHand``, ``lButtock lThigh lShin lFoot``) maps through ``shldr``, ``thigh``,
#: ``shin``, ``forearm`` and ``hand``; its ``lButtock`` is a pelvis bone, unused.
_LIMB_BASES: dict[str, tuple[str, ...]] = {
    "hip": ("upleg", "thigh", "upperleg", "femur", "hip"),
    "knee": ("leg", "calf", "knee", "lowerleg", "shin", "tibia"),
    "foot": ("foot", "ankle"),
    "shoulder": ("arm", "upperarm", "humerus", "shldr", "shoulder"),
    "elbow": ("forearm", "lowerarm", "elbow", "radius"),
    "wrist": ("wrist", "hand"),
}


def _side_aliases(side: str, bases: Sequence[str]) -> tuple[str, ...]:
    out: list[str] = []
    for base in bases:
        for tok in _SIDE_TOKENS[side]:
            out += [tok + base, base + tok]
    return tuple(out)


#: Normalised rig names per jaxfollow joint, in priority order.  ``spine`` has
#: none on purpose: it is always derived (see :func:`map_positions`) unless
#: the user maps it, because rigs disagree on which "Spine*" joint is mid-torso.
JOINT_ALIASES: dict[str, tuple[str, ...]] = {
    "hip": ("hips", "hip", "pelvis", "root"),
    **{
        f"{side}_{part}": _side_aliases(side, bases)
        for side in ("right", "left")
        for part, bases in _LIMB_BASES.items()
    },
    "thorax": ("lowerneck", "neck", "neck01", "necktwist01", "neck1", "neckbase"),
    "neck": ("head",),
    "head": ("headtop", "headtopend", "headend", "headnub", "headsite"),
}


#: Rig families told apart by joint names (normalised keys all present), first match wins.
RIG_SIGNATURES: tuple[tuple[str, frozenset[str]], ...] = (
    ("cmu_daz", frozenset({"hip", "abdomen", "chest", "lshldr", "lthigh", "lshin", "lfoot"})),
    ("cmu_cgspeed", frozenset({"hips", "lhipjoint", "leftupleg", "leftleg", "leftfoot"})),
    ("cmu_3dsmax", frozenset({"hips", "lefthip", "leftknee", "leftankle"})),
    ("iclone", frozenset({"lthigh", "lcalf", "lfoot", "lupperarm"})),
    ("mixamo", frozenset({"hips", "leftupleg", "leftleg", "leftarm", "leftforearm"})),
    ("unity", frozenset({"hips", "upperlegl", "lowerlegl", "footl"})),
)


def rig_name(bvh: BvhSkeleton) -> str:
    """The rig family of a parsed file (:data:`RIG_SIGNATURES`): ``"cmu_daz"`` (the
    cgspeed Daz-friendly conversion), ``"cmu_cgspeed"``, ``"cmu_3dsmax"``,
    ``"iclone"``, ``"mixamo"``, ``"unity"``, or ``"other"``."""
    keys = {normalize_joint_name(n) for n, e in zip(bvh.names, bvh.is_end_site) if not e}
    return next((name for name, sig in RIG_SIGNATURES if sig <= keys), "other")


def normalize_joint_name(name: str) -> str:
    """Rig joint name -> comparison key: ``"mixamorig:LeftUpLeg"`` -> ``"leftupleg"``,
    ``"CC_Base_L_Thigh"`` -> ``"lthigh"``, ``"UpperLeg_L"`` -> ``"upperlegl"``."""
    key = re.split(r"[:|]", name)[-1].lower()
    key = re.sub(r"[^a-z0-9]", "", key)
    for prefix in _RIG_PREFIXES:
        if key.startswith(prefix) and len(key) > len(prefix):
            key = key[len(prefix) :]
            break
    return key


@dataclasses.dataclass(frozen=True)
class JointMap:
    """How the 17 jaxfollow joints come from a rig.

    Attributes:
      source: per jaxfollow joint, the rig joint index used directly, or -1
        when the joint is derived.
      how: per jaxfollow joint, a human-readable description (rig name or the
        derivation), for reports and error messages.
    """

    source: tuple[int, ...]
    how: tuple[str, ...]


def map_joints(bvh: BvhSkeleton, mapping: Mapping[str, str] | None = None) -> JointMap:
    """Match the rig's joints to the 17 jaxfollow joints (:data:`JOINT_ALIASES`).

    Args:
      bvh: parsed file.
      mapping: optional ``{jaxfollow joint name: BVH joint name}`` that
        overrides the aliases (exact BVH name, or any name that normalises to
        the same key).
    Raises:
      ValueError listing the unmapped jaxfollow joints and the file's joint
      names, or naming a bad ``mapping`` entry.
    """
    by_key: dict[str, int] = {}
    for j, n in enumerate(bvh.names):
        if not bvh.is_end_site[j]:
            by_key.setdefault(normalize_joint_name(n), j)
    source = [-1] * skeleton.NUM_JOINTS
    how = [""] * skeleton.NUM_JOINTS
    for target, rig_name in (mapping or {}).items():
        t = skeleton.joint_index(target)  # raises for unknown jaxfollow names
        if rig_name in bvh.names:
            j = bvh.names.index(rig_name)
        elif normalize_joint_name(rig_name) in by_key:
            j = by_key[normalize_joint_name(rig_name)]
        else:
            raise ValueError(
                f"mapping {target!r} -> {rig_name!r}: no joint {rig_name!r} in the file; "
                f"its joints are: {', '.join(n for n, e in zip(bvh.names, bvh.is_end_site) if not e)}"
            )
        source[t], how[t] = j, f"{bvh.names[j]} (user mapping)"
    for t, name in enumerate(skeleton.JOINT_NAMES):
        if source[t] >= 0:
            continue
        for alias in JOINT_ALIASES.get(name, ()):
            if alias in by_key:
                source[t], how[t] = by_key[alias], bvh.names[by_key[alias]]
                break
    # Derivable joints: spine always, thorax without a neck joint, head
    # without a head-top joint (see map_positions).
    derivable = {skeleton.SPINE, skeleton.THORAX, skeleton.HEAD}
    missing = [
        skeleton.JOINT_NAMES[t] for t in range(skeleton.NUM_JOINTS)
        if source[t] < 0 and t not in derivable
    ]
    if source[skeleton.THORAX] < 0 and (
        source[skeleton.LEFT_SHOULDER] < 0 or source[skeleton.RIGHT_SHOULDER] < 0
    ):
        missing.append("thorax")
    if missing:
        names = [n for n, e in zip(bvh.names, bvh.is_end_site) if not e]
        raise ValueError(
            f"cannot map jaxfollow joints {missing} to this rig; pass "
            f"mapping={{jaxfollow name: BVH joint name}} for them ('neck' is the rig's head "
            f"joint, the skull base). The file's joints are: {', '.join(names)}"
        )
    for t in derivable:
        if source[t] < 0:
            how[t] = "derived"
    return JointMap(source=tuple(source), how=tuple(how))


def _chain(bvh: BvhSkeleton, ancestor: int, joint: int) -> list[int] | None:
    """Joint indices from ``ancestor`` down to ``joint`` (inclusive), or None."""
    path = [joint]
    while path[-1] != ancestor:
        p = bvh.parents[path[-1]]
        if p < 0:
            return None
        path.append(p)
    return path[::-1]


def map_positions(bvh: BvhSkeleton, jmap: JointMap) -> tuple[np.ndarray, tuple[str, ...]]:
    """Rig FK -> ``(F, 17, 3)`` in file units and axes, deriving missing joints.

    Derivations (documented choices, applied only where the rig or the user
    mapping gives no joint):

    * **thorax** (8): the neck-base joint when there is one; otherwise the
      midpoint of the two shoulder joints.
    * **neck/nose** (9): the rig's ``Head`` joint (the skull base, about nose
      height: the Human3.6M joint sits between thorax and head top).
    * **head** (10): a head-top joint (``HeadTop_End`` ...) if present; else the
      head joint's ``End Site`` when its offset is non-zero (the CMU rigs: the
      end of the head bone, mid-head, like Human3.6M's head joint); else a
      virtual end site: the head joint plus its global rotation applied to
      its own rest offset direction, :data:`HEAD_TO_LEG` times the rest leg
      length (hip -> ankle) long, the Human3.6M proportion.
    * **spine** (7): the point halfway (by rest length) along the rig's joint
      chain from the hip (root) joint to the thorax joint, interpolated
      between the two chain joints around it (Human3.6M's spine sits at
      233 / (233 + 257) = 0.48 of that chain); the hip-thorax midpoint when
      they are not on one chain.
    """
    src = list(jmap.source)
    how = list(jmap.how)
    head_j = src[skeleton.NECK]
    end_of_head = [
        j for j in range(len(bvh.names))
        if bvh.is_end_site[j] and bvh.parents[j] == head_j and np.linalg.norm(bvh.offsets[j]) > 0
    ]
    chain = None
    if src[skeleton.THORAX] >= 0:
        chain = _chain(bvh, src[skeleton.HIP], src[skeleton.THORAX])
    need = [j for j in src if j >= 0] + end_of_head + (chain or [])
    pos, rot = fk_with_rotations(bvh, need)
    out = np.zeros((bvh.num_frames, skeleton.NUM_JOINTS, 3))
    for t, j in enumerate(src):
        if j >= 0:
            out[:, t] = pos[:, j]
    if src[skeleton.THORAX] < 0:
        out[:, skeleton.THORAX] = 0.5 * (
            out[:, skeleton.LEFT_SHOULDER] + out[:, skeleton.RIGHT_SHOULDER]
        )
        how[skeleton.THORAX] = "derived: midpoint of the shoulders"
    if src[skeleton.HEAD] < 0:
        if end_of_head:
            out[:, skeleton.HEAD] = pos[:, end_of_head[0]]
            how[skeleton.HEAD] = f"{bvh.names[end_of_head[0]]} (end site of {bvh.names[head_j]})"
        else:
            direction = bvh.offsets[head_j]
            norm = np.linalg.norm(direction)
            length = HEAD_TO_LEG * 0.5 * (
                _rest_distance(bvh, src, skeleton.LEFT_HIP, skeleton.LEFT_FOOT, 0.0)
                + _rest_distance(bvh, src, skeleton.RIGHT_HIP, skeleton.RIGHT_FOOT, 0.0)
            )
            if norm == 0 or length == 0:
                raise ValueError(
                    "cannot place the head: the head joint has no end site and a zero "
                    "rest offset; map 'head' explicitly"
                )
            top = np.einsum("fij,j->fi", rot[:, head_j], direction / norm * length)
            out[:, skeleton.HEAD] = out[:, skeleton.NECK] + top
            how[skeleton.HEAD] = f"derived: virtual end site of {bvh.names[head_j]}"
    if src[skeleton.SPINE] < 0:
        if chain and len(chain) >= 2:
            seg = np.array([np.linalg.norm(bvh.offsets[j]) for j in chain[1:]])
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            half = 0.5 * cum[-1]
            k = int(np.clip(np.searchsorted(cum, half, side="right") - 1, 0, len(seg) - 1))
            w = (half - cum[k]) / seg[k] if seg[k] > 0 else 0.0
            out[:, skeleton.SPINE] = (1 - w) * pos[:, chain[k]] + w * pos[:, chain[k + 1]]
            how[skeleton.SPINE] = (
                f"derived: {w:.2f} of the way from {bvh.names[chain[k]]} to {bvh.names[chain[k + 1]]}"
            )
        else:
            out[:, skeleton.SPINE] = 0.5 * (out[:, skeleton.HIP] + out[:, skeleton.THORAX])
            how[skeleton.SPINE] = "derived: midpoint of hip and thorax"
    return out, tuple(how)


def _rest_distance(bvh: BvhSkeleton, src: list[int], a: int, b: int, fallback: float) -> float:
    """Rest-pose length of the joint chain between jaxfollow joints ``a`` and ``b``
    (sum of offset norms), or ``fallback`` when they are not on one chain."""
    if src[a] < 0 or src[b] < 0:
        return fallback
    chain = _chain(bvh, src[a], src[b])
    if chain is None:
        return fallback
    return float(sum(np.linalg.norm(bvh.offsets[j]) for j in chain[1:])) or fallback

