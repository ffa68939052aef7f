"""Procedural 3D human motion: the embedded default dataset (needs no files).

Used through :mod:`jaxfollow.data.synthetic` (``jaxfollow.data.synthetic(...)``,
:func:`synthetic_with_info`, :func:`synthetic_along_paths`).  Parts: the
argument checks and scenario mix (:mod:`.generate`), control signals per
motion kind (:mod:`.controls`), the gait simulation (:mod:`.gait`), the body
model (:mod:`.body`) and smooth random signals (:mod:`.signals`).

What it is
----------
A kinematic model of one person, driven by a few smooth control signals, that
produces :class:`~jaxfollow.data.clip.MotionClip` s in the project's format
(17 Human3.6M joints, metres, z-up, 10 Hz).  It exists so that every part of
jaxfollow -- training STPOTR/DMMGAN (thesis §2.2, §2.3), the follow-ahead
world and its curriculum (§3.2.2.4), the prediction-driven following of §3.3
-- runs and can be tested on a fresh machine.

* **Representation (§2.1.2 "human motion laws" and §2.1.2.1: joint angles,
  joint trajectories, the skeleton as a kinematic tree).**  The
  body is built from bone lengths (a stature ``H`` drawn per clip, 1.62-1.95 m,
  segment proportions after the usual anthropometric fractions of ``H``, each
  group varied by a few percent) and forward kinematics with simple joint
  angles in the body frame (pelvis yaw, trunk pitch/roll/twist, head yaw and
  pitch, shoulder flexion and abduction, elbow flexion); the legs are solved
  with two-link inverse kinematics from foot positions, so that thigh and
  shank keep their lengths exactly.  The body frame is then rotated by the
  heading (yaw) and translated along the ground path.  Bone lengths are
  constant within a clip.
* **Paths (§3.2.2.4 curriculum, and more).**  Ground-plane paths come from
  speed ``v(t)`` and yaw rate ``omega(t)`` integrated at an internal rate of
  at least 50 Hz: ``straight``, ``circle`` (radius 1.2-5 m, |omega| <= 0.8
  rad/s as in the thesis' "Circles" level), ``s_curve``, ``u_turn``,
  ``random_curve`` (smoothed random curvature, the "Smoothed curves" level),
  ``start_stop`` (smooth deceleration, standing, walking again),
  ``speed_change`` (speed varying smoothly within 0.35-1.75 m/s, a slow
  oscillation of period 5-10 s plus noise).  Start
  position and heading are random per clip; walking speeds lie in 0.3-1.8
  m/s.
* **Gait.**  The gait phase advances with cadence ``c(v)`` consistent with
  speed: step length ``L = 0.55 m * (H / 1.72) * v^0.7`` (times a per-clip style
  factor 0.93-1.07) and cadence
  ``v / L`` (about 1.3 steps/s at 0.3 m/s, 1.8 at 1.0 m/s, 2.2 at 1.8 m/s; steps
  0.24, 0.55 and 0.83 m for a 1.72 m person).
  Each foot is *fixed in the world* during stance (planted at touchdown a
  little ahead of the body), then swings to its next touchdown with a
  smooth (cubic) profile and a lift; the heel rises in late stance.  Feet
  therefore do not slide, also in turns and speed changes.  The pelvis bobs
  twice per stride (lowest at heel strike), sways laterally over the stance
  leg and rotates a little; the thorax counter-rotates; arms swing opposite to
  the legs with amplitude growing with speed; the trunk leans forward slightly
  with speed.  When the speed goes to zero the current step is completed and
  the gait fades into standing.
* **Off the body's axis (``off_axis``, 0 by default).**  A share of the
  walking clips get one episode in which the body turns away from the path
  (any direction: sideways, diagonally, backwards) for 3-8 s at 0.5-0.85 of
  the speed, then back; the feet land along the path at the body's step width
  and the steps shorten by up to half sideways (fast sidesteps cross over).
* **Standing (``stand``).**  Small smooth movements: postural sway, lateral
  weight shifts, trunk twist, head turns, arm movements.  The same signals,
  weighted by how slowly the person moves, play when a walker stops.
* **Sit-to-stand and stand-to-sit (§3.3, Fig. 3.12).**  A chair of seat
  height 0.42-0.48 m behind the feet: seated (thighs near horizontal, hands on
  the thighs), the trunk leans forward (up to 25-40 degrees), the hip moves
  forward over the feet and rises while the knees extend, and the trunk comes
  back upright (stand-to-sit is the same movement in reverse order).

What it is not
--------------
Not motion capture and not physics: no dynamics, no ground reaction forces,
no foot roll (the ``foot`` joint is the ankle, 0.039 H above the ground when
planted), no running, no interaction with other people or obstacles, and only
the motion types listed above.  Results on it say that code works, not how
a model does on real people (use Human3.6M or the CMU clips for that).

Sampling
--------
Paths, speeds and the gait phase are integrated at ``k * fps`` (``k =
ceil(50 / fps)``, so 50 Hz for the 10 Hz output) and the output keeps every
``k``-th sample, as the Human3.6M pipeline keeps every 5th frame of 50 Hz
capture (§2.3.2.1).  The body model is evaluated only at the kept instants,
which gives exactly the frames of the internal simulation decimated (a clip
made at 50 Hz, every 5th frame taken, equals the one made at 10 Hz).  The
body moves at under 1.1 strides/s, so the gait is resolved at 10 Hz; only a
swinging foot (0.25-0.4 s per swing) is sampled coarsely, as in real 10 Hz
data.  Generation is vectorised over time and over clips (in chunks of 128):
the body model runs once per chunk.
"""

from jaxfollow.data.procedural.controls import KINDS, SPEED_RANGE, WALKING_KINDS
from jaxfollow.data.procedural.generate import synthetic, synthetic_along_paths, synthetic_with_info

__all__ = ["KINDS", "WALKING_KINDS", "SPEED_RANGE", "synthetic", "synthetic_with_info", "synthetic_along_paths"]
