"""BVH motion capture -> :class:`MotionClip` (thesis §2.1.5.2, CMU motion capture).

A BVH file has a HIERARCHY (``ROOT`` / ``JOINT`` / ``End Site`` blocks, each
with an ``OFFSET`` and, for joints, ``CHANNELS``) and a MOTION section
(``Frames:``, ``Frame Time:``, one row of channel values per frame).  This
module parses it, runs forward kinematics over all frames at once with numpy,
maps the rig's joints onto the 17 jaxfollow joints (:data:`skeleton.JOINT_NAMES`),
converts to metres and the z-up world frame and resamples to 10 Hz.

Conventions used (those of the BVH format as written by MotionBuilder, the
CMU conversions and Blender's importer):

* Rotation channels are Euler angles in degrees.  A joint whose channels are
  ``Zrotation Xrotation Yrotation`` has the local rotation
  ``R = Rz(z) @ Rx(x) @ Ry(y)`` (channel order, left to right), and a child's
  position is ``p_child = p_joint + R_global_joint @ offset_child``.
* Position channels *replace* the matching component of the joint's
  ``OFFSET`` (the root's position channels are absolute positions).
* ``End Site`` blocks become leaf points named ``"<parent>_end"``; they carry
  no channels (the CMU 3dsMax rig's head end site is the end of its head
  bone, mid-head; the cgspeed rig's has a zero offset).

Output: joints ``(T, 17, 3)`` float32, metres, z-up, right-handed (a proper
rotation of the file's axes, so left stays left), 10 Hz.  The person faces
where they walk with their left hip on their left (tested on the CMU clips
with :func:`skeleton.facing_yaw`).

Joint mapping (:data:`JOINT_ALIASES`): every jaxfollow joint has an ordered
list of rig names; rig names are compared after
:func:`normalize_joint_name` (lower case, namespace such as ``mixamorig:``
dropped, non-alphanumerics and common rig prefixes such as ``CC_Base_``,
``Bip01`` removed), and the first alias present in the rig wins.  Side names
are generated for ``left``/``l`` as prefix or suffix (``LeftUpLeg``,
``L_Thigh``, ``UpperLeg_L``).  Joints a rig lacks are derived
(:func:`_map_positions`, documented there).  A user ``mapping`` overrides.
Rigs recognised without one: the CMU cgspeed (``LeftUpLeg``), cgspeed
Daz-friendly (``lThigh``, ``lShldr``), 3dsMax (``LeftHip``) conversions,
iClone ``CC_Base_``, Mixamo, Unity names (:func:`rig_name` tells them apart).

A leading calibration T-pose (and its blend into the motion), which many CMU
conversions start with, is detected by pose and dropped
(:func:`~jaxfollow.data.clip.leading_tpose_frames`; ``drop_tpose=False`` keeps it).
"""

from __future__ import annotations

import dataclasses
import gzip
import importlib.resources
import re
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from jaxfollow import skeleton
from jaxfollow.data.clip import TARGET_FPS, MotionClip, leading_tpose_frames, resample

# ---------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------

_ROT_AXES = {"xrotation": 0, "yrotation": 1, "zrotation": 2}
_POS_AXES = {"xposition": 0, "yposition": 1, "zposition": 2}


@dataclasses.dataclass(frozen=True)
class BvhSkeleton:
    """A parsed BVH file.

    Attributes:
      names: ``(J,)`` joint names in file order (end sites as ``"<parent>_end"``).
      parents: ``(J,)`` parent index, -1 for the root(s); parents precede children.
      offsets: ``(J, 3)`` rest offsets from the parent, file units.
      channels: per joint, the tuple of channel names (lower case, e.g.
        ``("xposition", "zrotation", ...)``); empty for end sites.
      channel_start: ``(J,)`` column of the joint's first channel in ``motion``.
      motion: ``(F, C)`` float64 channel values, degrees and file units.
      frame_time: seconds between frames.
      is_end_site: ``(J,)`` bool.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    channel_start: tuple[int, ...]
    motion: np.ndarray
    frame_time: float
    is_end_site: tuple[bool, ...]

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frame rate, rounded to a whole number when the file's 6-decimal frame time
        is that (0.008333 s -> 120 Hz, not 120.005 Hz)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 0.05 else fps


def parse_bvh(text: str, source: str = "<string>") -> BvhSkeleton:
    """Parse BVH text (``HIERARCHY`` + ``MOTION``) into a :class:`BvhSkeleton`.

    Raises ``ValueError`` naming ``source`` when the text is not BVH, the
    hierarchy is malformed, or the motion rows are truncated / not numbers /
    contain NaN.
    """
    head, motion_text = _split_motion(text, source)
    tokens = head.split()
    if not tokens or tokens[0].upper() != "HIERARCHY":
        raise ValueError(
            f"{source}: not a BVH file (expected it to start with 'HIERARCHY', "
            f"found {' '.join(tokens[:3])!r})"
        )
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    starts: list[int] = []
    end_site: list[bool] = []
    n_channels = 0
    stack: list[int] = []
    pending: int | None = None  # joint whose '{' is expected next
    i = 1

    def need(k: int, what: str) -> list[str]:
        if i + k > len(tokens):
            raise ValueError(f"{source}: hierarchy ends inside {what}")
        return tokens[i : i + k]

    while i < len(tokens):
        tok = tokens[i]
        up = tok.upper()
        if up in ("ROOT", "JOINT"):
            (name,) = need(2, tok)[1:]
            if up == "JOINT" and not stack:
                raise ValueError(f"{source}: JOINT {name!r} outside any ROOT")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            starts.append(n_channels)
            end_site.append(False)
            pending = len(names) - 1
            i += 2
        elif up == "END":
            if not stack:
                raise ValueError(f"{source}: End Site outside any joint")
            parent = stack[-1]
            names.append(f"{names[parent]}_end")
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            starts.append(n_channels)
            end_site.append(True)
            pending = len(names) - 1
            i += 2  # 'End Site'
        elif tok == "{":
            if pending is None:
                raise ValueError(f"{source}: unexpected '{{' in hierarchy")
            stack.append(pending)
            pending = None
            i += 1
        elif tok == "}":
            if not stack:
                raise ValueError(f"{source}: unbalanced '}}' in hierarchy")
            stack.pop()
            i += 1
        elif up == "OFFSET":
            if not stack:
                raise ValueError(f"{source}: OFFSET outside any joint")
            vals = need(4, "OFFSET")[1:]
            try:
                offsets[stack[-1]] = [float(v) for v in vals]
            except ValueError:
                raise ValueError(f"{source}: bad OFFSET {' '.join(vals)!r}") from None
            i += 4
        elif up == "CHANNELS":
            if not stack:
                raise ValueError(f"{source}: CHANNELS outside any joint")
            try:
                k = int(need(2, "CHANNELS")[1])
            except ValueError:
                raise ValueError(f"{source}: bad CHANNELS count {tokens[i + 1]!r}") from None
            chans = tuple(c.lower() for c in need(2 + k, "CHANNELS")[2:])
            for c in chans:
                if c not in _ROT_AXES and c not in _POS_AXES:
                    raise ValueError(f"{source}: unknown channel {c!r} in joint {names[stack[-1]]!r}")
            j = stack[-1]
            channels[j] = chans
            starts[j] = n_channels
            n_channels += k
            i += 2 + k
        else:
            raise ValueError(f"{source}: unexpected token {tok!r} in hierarchy")
    if stack:
        raise ValueError(f"{source}: hierarchy has {len(stack)} unclosed '{{'")
    if not names:
        raise ValueError(f"{source}: no joints in hierarchy")

    frames, frame_time, rows = _parse_motion(motion_text, source)
    values = rows.split()
    if len(values) != frames * n_channels:
        got_rows = len(values) / max(n_channels, 1)
        raise ValueError(
            f"{source}: motion is truncated or malformed: header says {frames} frames x "
            f"{n_channels} channels = {frames * n_channels} values, found {len(values)} "
            f"(~{got_rows:.1f} rows)"
        )
    try:
        motion = np.asarray(values, dtype=np.float64).reshape(frames, n_channels)
    except ValueError:
        raise ValueError(f"{source}: motion rows contain non-numeric values") from None
    bad = ~np.isfinite(motion)
    if bad.any():
        rows_bad = np.unique(np.nonzero(bad)[0])
        raise ValueError(
            f"{source}: motion has {int(bad.sum())} NaN/inf values in {len(rows_bad)} "
            f"frames (first at frame {int(rows_bad[0])})"
        )
    return BvhSkeleton(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.asarray(offsets, dtype=np.float64),
        channels=tuple(channels),
        channel_start=tuple(starts),
        motion=motion,
        frame_time=frame_time,
        is_end_site=tuple(end_site),
    )


def _split_motion(text: str, source: str) -> tuple[str, str]:
    """(hierarchy text, text after the ``MOTION`` line)."""
    m = re.search(r"^\s*MOTION\s*$", text, flags=re.MULTILINE | re.IGNORECASE)
    if m is None:
        if not text.lstrip().upper().startswith("HIERARCHY"):
            start = text.lstrip()[:20]
            raise ValueError(f"{source}: not a BVH file (starts with {start!r}, expected 'HIERARCHY')")
        raise ValueError(f"{source}: BVH file has no MOTION section (truncated?)")
    return text[: m.start()], text[m.end() :]


def _parse_motion(text: str, source: str) -> tuple[int, float, str]:
    mf = re.match(r"\s*Frames\s*:\s*(\S+)\s*\n?", text, flags=re.IGNORECASE)
    if mf is None:
        raise ValueError(f"{source}: MOTION section lacks 'Frames:'")
    rest = text[mf.end() :]
    mt = re.match(r"\s*Frame\s+Time\s*:\s*(\S+)", rest, flags=re.IGNORECASE)
    if mt is None:
        raise ValueError(f"{source}: MOTION section lacks 'Frame Time:'")
    try:
        frames = int(mf.group(1))
        frame_time = float(mt.group(1))
    except ValueError:
        raise ValueError(
            f"{source}: bad 'Frames: {mf.group(1)}' or 'Frame Time: {mt.group(1)}'"
        ) from None
    if frames < 0:
        raise ValueError(f"{source}: negative frame count {frames}")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"{source}: Frame Time must be positive, got {frame_time}")
    return frames, frame_time, rest[mt.end() :]


# ---------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------


def _axis_rotation(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices about x (0), y (1) or z (2): ``(F,) -> (F, 3, 3)``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def forward_kinematics(bvh: BvhSkeleton, joints: Sequence[int] | None = None) -> np.ndarray:
    """Global joint positions of every frame, ``(F, J, 3)`` in file units and axes.

    ``p_j = p_parent + R_parent @ t_j`` and ``R_j = R_parent @ R_local_j`` with
    ``R_local_j`` the product of the joint's rotation channels in channel order
    and ``t_j`` its offset (position channels replacing components).

    Args:
      bvh: parsed file.
      joints: indices whose positions are needed (default all); only they and
        their ancestors are computed, the rest are left NaN.
    """
    return _fk(bvh, joints)[0]


def _fk(bvh: BvhSkeleton, joints: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(F, J, 3)`` and global rotations ``(F, J, 3, 3)`` (see :func:`forward_kinematics`)."""
    n_j, n_f = len(bvh.names), bvh.num_frames
    needed = np.zeros(n_j, dtype=bool)
    for j in range(n_j) if joints is None else joints:
        while j >= 0 and not needed[j]:
            needed[j] = True
            j = bvh.parents[j]
    pos = np.full((n_f, n_j, 3), np.nan)
    rot = np.full((n_f, n_j, 3, 3), np.nan)
    for j in range(n_j):
        if not needed[j]:
            continue
        trans = np.broadcast_to(bvh.offsets[j], (n_f, 3)).copy()
        local = np.broadcast_to(np.eye(3), (n_f, 3, 3))
        for k, ch in enumerate(bvh.channels[j]):
            col = bvh.motion[:, bvh.channel_start[j] + k]
            if ch in _POS_AXES:
                trans[:, _POS_AXES[ch]] = col
            else:
                local = local @ _axis_rotation(_ROT_AXES[ch], np.deg2rad(col))
        p = bvh.parents[j]
        if p < 0:
            pos[:, j] = trans
            rot[:, j] = local
        else:
            pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], trans)
            rot[:, j] = rot[:, p] @ local
    return pos, rot


# ---------------------------------------------------------------------------
# Joint mapping
# ---------------------------------------------------------------------------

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
#: none on purpose: it is always derived (see :func:`_map_positions`) unless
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
    # without a head-top joint (see _map_positions).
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


def _map_positions(bvh: BvhSkeleton, jmap: JointMap) -> tuple[np.ndarray, tuple[str, ...]]:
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
    pos, rot = _fk(bvh, need)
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


#: Human3.6M neck/nose -> head length over the leg (hip -> knee -> ankle)
#: length: 115.0 / (442.9 + 454.2) mm (subject S1 bone lengths).
HEAD_TO_LEG: float = 0.128


def _rest_distance(bvh: BvhSkeleton, src: list[int], a: int, b: int, fallback: float) -> float:
    """Rest-pose length of the joint chain between jaxfollow joints ``a`` and ``b``
    (sum of offset norms), or ``fallback`` when they are not on one chain."""
    if src[a] < 0 or src[b] < 0:
        return fallback
    chain = _chain(bvh, src[a], src[b])
    if chain is None:
        return fallback
    return float(sum(np.linalg.norm(bvh.offsets[j]) for j in chain[1:])) or fallback


# ---------------------------------------------------------------------------
# Units and axes
# ---------------------------------------------------------------------------

#: Metres per file unit.  ``inch_cmu``: the CMU ASF length unit (1/0.45 inch,
#: 0.0254 / 0.45 m), used by the cgspeed BVH conversion.
UNIT_SCALES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch_cmu": 0.0254 / 0.45}

#: Proper rotations taking a file's up axis to +z (right-handedness kept):
#: y-up (x, y, z) -> (x, -z, y); z-up unchanged; the others likewise.
_TO_Z_UP: dict[str, np.ndarray] = {
    "z": np.eye(3),
    "-z": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "x": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    "-x": np.array([[0.0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
}

#: Height of the ankle joint over the floor when the foot is flat (the CMU
#: clips whose floor is at 0 have their lowest ankle at 0.08-0.10 m).
ANKLE_HEIGHT_M: float = 0.08

_TYPICAL_HEIGHT_M = 1.5  # head joint over ankle of an adult, for unit detection


def detect_up_axis(joints: np.ndarray) -> str:
    """``"y"``, ``"z"``, ``"-y"``, ... : the file axis along which head is above feet.

    ``joints``: ``(F, 17, 3)`` mapped positions in file axes.
    """
    feet = 0.5 * (joints[:, skeleton.LEFT_FOOT] + joints[:, skeleton.RIGHT_FOOT])
    v = np.median(joints[:, skeleton.HEAD] - feet, axis=0)
    axis = int(np.argmax(np.abs(v)))
    return ("" if v[axis] > 0 else "-") + "xyz"[axis]


def body_height(joints_z_up: np.ndarray) -> float:
    """Median over frames of head z minus the lower foot z, ``(F, 17, 3) -> float``."""
    feet = np.minimum(joints_z_up[:, skeleton.LEFT_FOOT, 2], joints_z_up[:, skeleton.RIGHT_FOOT, 2])
    return float(np.median(joints_z_up[:, skeleton.HEAD, 2] - feet))


def _ground(joints: np.ndarray, ground: bool | str) -> np.ndarray:
    """Shift z of metre-scale z-up joints ``(F, 17, 3)`` per the ``ground`` rule of :func:`load_bvh`."""
    if ground not in (True, False, "auto"):
        raise ValueError(f"ground must be True, False or 'auto', got {ground!r}")
    lowest = float(np.min(joints[:, [skeleton.LEFT_FOOT, skeleton.RIGHT_FOOT], 2]))
    if ground is True or (ground == "auto" and not 0.0 <= lowest <= 0.25):
        joints = joints.copy()
        joints[..., 2] -= lowest - ANKLE_HEIGHT_M
    return joints


def detect_units(height_in_units: float) -> str:
    """Name in :data:`UNIT_SCALES` whose scale brings a body of this height
    (head over feet, file units) nearest a 1.5 m adult, on a log scale.

    Raises ``ValueError`` when even the best candidate gives a body outside
    0.8-2.6 m (pass ``units=``).
    """
    if not height_in_units > 0:
        raise ValueError(f"cannot detect units: body height {height_in_units} <= 0 (is the rig upside down?)")
    best = min(UNIT_SCALES, key=lambda u: abs(np.log(height_in_units * UNIT_SCALES[u] / _TYPICAL_HEIGHT_M)))
    metres = height_in_units * UNIT_SCALES[best]
    if not 0.8 <= metres <= 2.6:
        raise ValueError(
            f"cannot detect units: body is {height_in_units:.3g} file units tall, which is "
            f"{metres:.2f} m at the closest unit {best!r}; pass units= (one of "
            f"{sorted(UNIT_SCALES)} or metres per unit)"
        )
    return best


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------

#: Actions of the CMU trials the project carries (README of the data folder).
_CMU_ACTIONS: dict[tuple[int, int], str] = {
    (2, 1): "walk", (2, 2): "walk", (2, 3): "run",
    (3, 1): "walk", (3, 2): "walk",  # walk on uneven terrain
    (5, 1): "walk", (16, 11): "walk",  # walk, veer left
    (131, 2): "walk",  # start, walk, stop (stylised)
}
_ACTION_WORDS = ("walk", "run", "jog", "jump", "sit", "stand", "dance", "turn")


def _clip_stem(name: str) -> str:
    return re.sub(r"\.bvh(\.gz)?$", "", Path(name).name, flags=re.IGNORECASE)


def _subject_action(stem: str) -> tuple[str, str]:
    """``"cmu_002_01_iclone"`` -> (``"cmu_002"``, ``"walk"``); others -> (stem, keyword or "")."""
    m = re.match(r"cmu_?(\d+)_(\d+)", stem, flags=re.IGNORECASE)
    if m:
        subj, trial = int(m.group(1)), int(m.group(2))
        return f"cmu_{subj:03d}", _CMU_ACTIONS.get((subj, trial), "")
    low = stem.lower()
    return stem, next((w for w in _ACTION_WORDS if w in low), "")


def _read_text(path: Path) -> str:
    if not path.exists():
        raise FileNotFoundError(f"BVH file not found: {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a BVH file (use load_bvh_folder)")
    raw = path.read_bytes()
    return _decode(raw, str(path))


def _decode(raw: bytes, source: str) -> str:
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as e:
            raise ValueError(f"{source}: broken gzip data ({e})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
        if "HIERARCHY" not in text[:1000].upper():
            raise ValueError(f"{source}: not a BVH file (binary data)") from None
        return text


def convert_bvh(
    bvh: BvhSkeleton,
    mapping: Mapping[str, str] | None = None,
    up_axis: str | None = None,
    units: str | float | None = None,
    ground: bool | str = "auto",
    source: str = "<bvh>",
    drop_tpose: bool = True,
) -> tuple[np.ndarray, dict]:
    """Parsed BVH -> 17 joints in metres, z-up, at the file's frame rate.

    With ``drop_tpose`` the leading calibration T-pose and its blend into the
    motion (:func:`~jaxfollow.data.clip.leading_tpose_frames`) are dropped.

    Returns:
      joints ``(F, 17, 3)`` float64 and a dict ``info`` with ``up_axis`` and
      ``units`` (given or detected), ``scale`` (metres per unit), ``fps_in``,
      ``frames_in`` (in the file), ``tpose_frames`` (leading frames dropped),
      ``rig`` (:func:`rig_name`) and ``mapping`` (per jaxfollow joint, the rig
      joint or derivation).
    """
    if bvh.num_frames == 0:
        raise ValueError(f"{source}: the file has no motion frames")
    jmap = map_joints(bvh, mapping)
    raw, how = _map_positions(bvh, jmap)
    if up_axis is None:
        up_axis = detect_up_axis(raw)
    key = up_axis.lower().replace("+", "")
    if key not in _TO_Z_UP:
        raise ValueError(f"up_axis must be one of {sorted(_TO_Z_UP)}, got {up_axis!r}")
    joints = raw @ _TO_Z_UP[key].T
    if units is None:
        try:
            units = detect_units(body_height(joints))
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
    if isinstance(units, str):
        if units not in UNIT_SCALES:
            raise ValueError(f"units must be one of {sorted(UNIT_SCALES)} or a float, got {units!r}")
        scale = UNIT_SCALES[units]
    else:
        scale = float(units)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"units scale must be a positive number of metres per unit, got {units!r}")
    joints = joints * scale
    n_tpose = leading_tpose_frames(joints, bvh.fps) if drop_tpose else 0
    joints = _ground(joints[n_tpose:], ground)
    info = {
        "up_axis": key, "units": units, "scale": scale, "fps_in": bvh.fps,
        "frames_in": bvh.num_frames, "tpose_frames": n_tpose, "rig": rig_name(bvh),
        "mapping": dict(zip(skeleton.JOINT_NAMES, how)),
    }
    return joints, info


def bvh_to_clip(
    bvh: BvhSkeleton,
    mapping: Mapping[str, str] | None = None,
    fps: float = TARGET_FPS,
    up_axis: str | None = None,
    units: str | float | None = None,
    name: str = "",
    subject: str = "",
    action: str = "",
    min_frames: int = 1,
    ground: bool | str = "auto",
    source: str = "<bvh>",
    drop_tpose: bool = True,
) -> MotionClip:
    """Parsed BVH -> :class:`MotionClip` (see :func:`load_bvh` for the arguments)."""
    joints, _ = convert_bvh(bvh, mapping, up_axis, units, ground, source, drop_tpose)
    joints = resample(joints.astype(np.float32), bvh.fps, fps)
    if joints.shape[0] < min_frames:
        raise ValueError(
            f"{source}: clip too short: {joints.shape[0]} frames at {fps:g} Hz "
            f"({bvh.num_frames} at {bvh.fps:g} Hz in the file), need at least {min_frames}"
        )
    return MotionClip(joints=joints, fps=float(fps), name=name, subject=subject, action=action)


def bvh_info(path: str | Path, **kwargs) -> dict:
    """What :func:`load_bvh` would detect for a file: up axis, units, scale,
    frame rate, rig, joint mapping, T-pose frames dropped (``kwargs``: ``mapping``,
    ``up_axis``, ``units``, ``ground``, ``drop_tpose``; see :func:`convert_bvh`)."""
    path = Path(path)
    bvh = parse_bvh(_read_text(path), source=str(path))
    return convert_bvh(bvh, source=str(path), **kwargs)[1]


def load_bvh(
    path: str | Path,
    mapping: Mapping[str, str] | None = None,
    fps: float = TARGET_FPS,
    up_axis: str | None = None,
    units: str | float | None = None,
    name: str | None = None,
    subject: str | None = None,
    action: str | None = None,
    min_frames: int = 1,
    ground: bool | str = "auto",
    drop_tpose: bool = True,
) -> MotionClip:
    """Load a BVH file (``.bvh`` or gzipped ``.bvh.gz``) as a 17-joint clip.

    Args:
      path: the file.
      mapping: ``{jaxfollow joint name: BVH joint name}`` overriding the alias
        table (:data:`JOINT_ALIASES`), e.g. ``{"hip": "pelvis"}``.
      fps: output frame rate (10 Hz, thesis §2.3.2.1); resampled with
        :func:`~jaxfollow.data.clip.resample`.
      up_axis: the file's up axis (``"y"``, ``"z"``, ``"-y"``, ...); detected
        from head-above-feet when None.  Output is always z-up, right-handed.
      units: ``"m"``, ``"cm"``, ``"mm"``, ``"inch_cmu"`` or metres per unit;
        detected from the body height when None.
      name, subject, action: clip labels; default from the file name (CMU
        ``cmu_<subject>_<trial>`` files get ``"cmu_002"`` and the known action).
      min_frames: raise when fewer frames than this remain at ``fps``
        (``25`` = one 5+20 prediction window).
      ground: vertical placement.  ``"auto"`` (default) keeps the file's
        heights unless its floor is evidently elsewhere (lowest ankle over
        the clip below 0 m or above 0.25 m, as in some iClone exports), then
        shifts z so that the lowest ankle is at :data:`ANKLE_HEIGHT_M`;
        ``True`` always does that shift; ``False`` never.
      drop_tpose: drop a leading calibration T-pose and its blend into the
        motion, detected by pose
        (:func:`~jaxfollow.data.clip.leading_tpose_frames`), before resampling.
    Returns:
      :class:`MotionClip`, joints ``(T, 17, 3)`` float32 metres, z-up.
    Raises:
      FileNotFoundError for a missing file; ValueError for a file that is not
      BVH, truncated or NaN motion, unmappable joints, undetectable units, or
      a clip shorter than ``min_frames``.
    """
    path = Path(path)
    text = _read_text(path)
    bvh = parse_bvh(text, source=str(path))
    stem = _clip_stem(path.name)
    subj, act = _subject_action(stem)
    return bvh_to_clip(
        bvh, mapping=mapping, fps=fps, up_axis=up_axis, units=units,
        name=stem if name is None else name,
        subject=subj if subject is None else subject,
        action=act if action is None else action,
        min_frames=min_frames, ground=ground, source=str(path), drop_tpose=drop_tpose,
    )


def load_bvh_folder(path: str | Path, pattern: str = "*.bvh*", **kwargs) -> list[MotionClip]:
    """Every BVH file in a folder matching ``pattern`` (sorted by name), loaded
    with :func:`load_bvh` (``kwargs`` passed on; ``name`` is always the file stem).

    Raises ``FileNotFoundError`` for a missing folder and ``ValueError`` when
    nothing matches.
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"BVH folder not found: {path}")
    files = sorted(p for p in path.glob(pattern) if p.is_file())
    if not files:
        raise ValueError(f"no files matching {pattern!r} in {path}")
    kwargs.pop("name", None)
    return [load_bvh(f, **kwargs) for f in files]


def _embedded_dir():
    return importlib.resources.files("jaxfollow").joinpath("assets", "cmu")


def embedded_cmu_names() -> list[str]:
    """Names of the CMU clips shipped in ``jaxfollow/assets/cmu`` (sorted)."""
    return sorted(_clip_stem(f.name) for f in _embedded_dir().iterdir() if f.name.endswith(".bvh.gz"))


def embedded_cmu(names: Sequence[str] | None = None, **kwargs) -> list[MotionClip]:
    """The CMU motion-capture clips carried in the package, as 10 Hz clips.

    The data was obtained from mocap.cs.cmu.edu (created with funding from NSF
    EIA-0196217); see ``assets/cmu/README.md`` for the terms.  Needs no files
    outside the package.

    Args:
      names: clip names (``"cmu_16_11"``, ``.bvh``/``.bvh.gz`` suffix allowed);
        all of them when None.
      kwargs: passed to the loader (``fps``, ``min_frames``, ...);
        ``drop_tpose`` is False unless given, so that these clips load as they
        always have (``cmu_003_02_iclone`` keeps its first 0.4 s of T-pose arms;
        :func:`jaxfollow.data.real_corpus` has it dropped).
    """
    kwargs.setdefault("drop_tpose", False)
    available = embedded_cmu_names()
    wanted = available if names is None else [_clip_stem(n) for n in names]
    unknown = [n for n in wanted if n not in available]
    if unknown:
        raise ValueError(f"unknown embedded CMU clips {unknown}; available: {available}")
    clips = []
    for stem in wanted:
        res = _embedded_dir().joinpath(stem + ".bvh.gz")
        source = f"jaxfollow/assets/cmu/{stem}.bvh.gz"
        bvh = parse_bvh(_decode(res.read_bytes(), source), source=source)
        subj, act = _subject_action(stem)
        clips.append(
            bvh_to_clip(
                bvh, name=stem, subject=subj, action=act, source=source, **kwargs
            )
        )
    return clips
