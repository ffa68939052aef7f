"""BVH text -> :class:`BvhSkeleton` (hierarchy and motion channels), and reading BVH files.

A BVH file has a HIERARCHY (``ROOT`` / ``JOINT`` / ``End Site`` blocks, each
with an ``OFFSET`` and, for joints, ``CHANNELS``) and a MOTION section
(``Frames:``, ``Frame Time:``, one row of channel values per frame).
``End Site`` blocks become leaf points named ``"<parent>_end"`` with no
channels.  Plain and gzipped files are read (:func:`read_bvh_text`).
"""

from __future__ import annotations

import dataclasses
import gzip
import re
from pathlib import Path

import numpy as np

from jaxfollow.data.clip import nonfinite_summary

#: Channel name -> axis (0 x, 1 y, 2 z), rotations and positions.
ROT_AXES = {"xrotation": 0, "yrotation": 1, "zrotation": 2}
POS_AXES = {"xposition": 0, "yposition": 1, "zposition": 2}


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

    def add_point(name: str, parent: int, is_end: bool) -> int:
        """Append a joint or end site (zero offset, no channels yet); its index."""
        names.append(name)
        parents.append(parent)
        offsets.append([0.0, 0.0, 0.0])
        channels.append(())
        starts.append(n_channels)
        end_site.append(is_end)
        return len(names) - 1

    while i < len(tokens):
        tok = tokens[i]
        up = tok.upper()
        if up in ("ROOT", "JOINT"):
            (name,) = need(2, tok)[1:]
            if up == "JOINT" and not stack:
                raise ValueError(f"{source}: JOINT {name!r} outside any ROOT")
            pending = add_point(name, stack[-1] if stack else -1, False)
            i += 2
        elif up == "END":
            if not stack:
                raise ValueError(f"{source}: End Site outside any joint")
            pending = add_point(f"{names[stack[-1]]}_end", stack[-1], True)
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
                if c not in ROT_AXES and c not in POS_AXES:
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
    nonfinite = nonfinite_summary(motion)
    if nonfinite:
        raise ValueError(f"{source}: motion has {nonfinite}")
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
    """(frame count, frame time in s, the text of the motion rows) after the ``MOTION`` line."""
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


def read_bvh_text(path: Path) -> str:
    """The text of a BVH file, plain or gzipped (:func:`decode_bvh`).

    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a
    folder or undecodable data.
    """
    if not path.exists():
        raise FileNotFoundError(f"BVH file not found: {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a BVH file (use load_bvh_folder)")
    raw = path.read_bytes()
    return decode_bvh(raw, str(path))


def decode_bvh(raw: bytes, source: str) -> str:
    """File bytes -> text: gunzipped when gzip data, UTF-8 or else Latin-1 (when it is BVH)."""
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

