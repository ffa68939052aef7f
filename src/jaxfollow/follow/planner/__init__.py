"""Time-elastic-band trajectory optimiser (the TEB substitute; thesis §3.2.2, §3.2.3).

The thesis drives the robot to a navigational goal with the TEB local planner,
treating the person as a dynamic obstacle (§3.2.2: "A Time Elastic Bands (TEB)
motion planner is used to navigate toward this goal, while treating the person
as a dynamic obstacle"; HC uses the same planner, §3.2.3).  This package is a
small, fixed-size, differentiable re-implementation of the same idea
(follow-notes.md, "The planner the thesis used (TEB) and what replaces it"):

* variables: ``K`` robot poses ``(x, y, theta)`` (``poses[0]`` is fixed to the
  current robot pose) and the ``K - 1`` time intervals between them;
* cost (:mod:`.costs`): a sum of squared (hinge) residuals, each weighted like
  TEB's g2o edges (``cost = weight * e**2``): linear / angular velocity
  limits, linear / angular acceleration limits (including the current robot
  velocity at the start and a stop at the goal unless ``free_goal_vel``),
  nonholonomic kinematics ``(cos t1 + cos t2) dy - (sin t1 + sin t2) dx``,
  forward driving, time optimality (``dt``), distance to the person *now* and
  at its predicted position at each pose's time (constant velocity, or a
  given prediction) with a minimum distance plus an inflation zone, checked
  at the poses and at the midpoints of the segments, and the goal pose
  (position and heading) at the end of the band;
* solver (:mod:`.solver`): a fixed number of Levenberg–Marquardt iterations
  in one ``lax.scan``.  With the pose times as variables in place of the
  intervals (:mod:`.jacobian`) every residual touches at most three
  neighbouring poses, so the Jacobian's few non-zero partials are written in
  closed form and ``J^T J`` is block-banded (4 x 4 blocks, two off the
  diagonal); the Marquardt-damped step of the intervals maps exactly onto
  that banded system, gathered into dense matrices and solved by the batched Cholesky (:mod:`.banded`);
  then a four-point backtracking search along the step;
* warm start and band geometry (:mod:`.band`): the previous plan advanced in
  time by one control period, with a sanity reset to a fresh band (bent
  around the person's current and predicted position when the straight line
  passes close to them) when the warm start is not finite, has drifted from
  the robot or the goal, or costs more than the fresh band;
* command: the band's mean ``(v, w)`` over the first control period, clipped
  to the limits, then a speed-and-separation safety filter (:mod:`.safety`:
  the robot must be able to brake before ``safety_dist`` from the person).

Settings and YAML: :mod:`.params` (:class:`PlannerParams`,
a YAML of its fields).  Follow-ahead goals live in the person's frame,
so by default the goal is taken to move with the person
(``goal_follows_person``); set it False for a fixed world goal.

Lanes: every internal function works on arrays whose last axis runs over
episodes (``N`` of them; ``N = 1`` for a single plan).  Band quantities are
``(K, N)`` (one row per pose) or ``(K - 1, N)`` (per interval), scalars per
episode ``(N,)``, so all the work (residuals, normal equations, the banded
Cholesky, band set-up, warm start, command) runs element-wise along the
episodes.  :func:`plan_step` (one episode) and :func:`plan_step_batch` (a
leading batch axis) are thin wrappers around the same lanes code; under
``jax.vmap`` (the batched world) :func:`plan_step` runs as
:func:`plan_step_batch` (a ``custom_vmap`` rule), so the episodes are lanes
there too.

Everything is pure, ``jit``/``vmap``-able and differentiable in reverse mode
(the iterations are unrolled through ``lax.scan``), so the command's gradient
with respect to the goal and the person's position is available;
:func:`plan_step` has no forward mode (``jax.jvp``), :func:`plan_step_batch` has both.  :func:`plan_step` plans
for one robot; batch it with ``jax.vmap`` or call :func:`plan_step_batch`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxfollow.follow.planner.band import _Ctx, _fresh_band, _move_time, _person_at, _wrap  # noqa: F401
from jaxfollow.follow.planner.costs import _pack, _plan_cost_lanes, _residuals, _segment_vel, _unpack  # noqa: F401
from jaxfollow.follow.planner.jacobian import normal_equations  # noqa: F401
from jaxfollow.follow.planner.params import Plan, PlannerParams, load_planner_params
from jaxfollow.follow.planner.solver import _lm, _plan_step_lanes  # noqa: F401

__all__ = [
    "PlannerParams",
    "Plan",
    "plan_init",
    "plan_init_batch",
    "plan_step",
    "plan_step_batch",
    "plan_cost",
    "plan_velocities",
    "load_planner_params",
]


def _float(x):
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.float32)


def _check(name, x, shape, fn):
    x = _float(x)
    if x.shape != shape:
        raise ValueError(f"{fn}: {name} must have shape {shape}, got {x.shape}")
    return x


def _ctx_lanes(robot_vel, goal, person_xy, person_vel, person_pred, dtype):
    """Lanes context from batch-major arrays ``(N, 2)``, ``(N, 3)``, ``(N, 2)``, ``(N, 2)``, ``(N, H, 2)``."""
    rv, g, p, pv = (jnp.asarray(a, dtype).T for a in (robot_vel, goal, person_xy, person_vel))
    pred = None if person_pred is None else jnp.transpose(jnp.asarray(person_pred, dtype), (1, 2, 0))
    return _Ctx(v0=rv[0], w0=rv[1], gx=g[0], gy=g[1], gth=g[2], px=p[0], py=p[1], pvx=pv[0], pvy=pv[1], pred=pred)


def _band_lanes(plan: Plan, dtype):
    """``Plan`` with poses ``(N, K, 3)``, dts ``(N, K - 1)`` -> lanes ``(X, Y, TH, DT)``."""
    P = jnp.asarray(plan.poses, dtype)
    return P[..., 0].T, P[..., 1].T, P[..., 2].T, jnp.asarray(plan.dts, dtype).T


def _band_plan(band) -> Plan:
    X, Y, TH, DT = band
    return Plan(poses=jnp.stack([X.T, Y.T, TH.T], -1), dts=DT.T)


def plan_init_batch(robot_pose, goal, params: PlannerParams, person_xy=None, person_vel=None) -> Plan:
    """Fresh bands for a batch: ``robot_pose`` / ``goal`` ``(B, 3)``, ``person_xy`` /
    ``person_vel`` ``(B, 2)`` or None; returns a ``Plan`` with poses ``(B, K, 3)``."""
    robot_pose = _float(robot_pose)
    dtype = robot_pose.dtype
    if robot_pose.ndim != 2 or robot_pose.shape[-1] != 3:
        raise ValueError(f"plan_init_batch: robot_pose must have shape (B, 3), got {robot_pose.shape}")
    B = robot_pose.shape[0]
    goal = _check("goal", goal, (B, 3), "plan_init_batch").astype(dtype)
    if person_xy is None:
        person_xy = robot_pose[:, :2] + 1e6  # far away: no bend
    person_xy = _check("person_xy", person_xy, (B, 2), "plan_init_batch").astype(dtype)
    person_vel = jnp.zeros((B, 2), dtype) if person_vel is None else _check("person_vel", person_vel, (B, 2), "plan_init_batch")
    c = _ctx_lanes(jnp.zeros((B, 2), dtype), goal, person_xy, person_vel, None, dtype)
    r = robot_pose.T
    return _band_plan(_fresh_band(r[0], r[1], r[2], c, params))


def plan_init(robot_pose, goal, params: PlannerParams, person_xy=None, person_vel=None) -> Plan:
    """A fresh band from ``robot_pose`` ``(3,)`` to ``goal`` ``(3,)`` (x, y m; theta rad).

    Straight line with headings along the direction of travel (bent around
    ``person_xy`` ``(2,)`` if given and close to the line); intervals from a
    rest-to-rest move over the band.  Batched form: :func:`plan_init_batch`.
    """
    robot_pose = _check("robot_pose", robot_pose, (3,), "plan_init")
    goal = _check("goal", goal, (3,), "plan_init")
    px = None if person_xy is None else _check("person_xy", person_xy, (2,), "plan_init")[None]
    pv = None if person_vel is None else _check("person_vel", person_vel, (2,), "plan_init")[None]
    plan = plan_init_batch(robot_pose[None], goal[None], params, px, pv)
    return jax.tree_util.tree_map(lambda a: a[0], plan)


def plan_step_batch(plan: Plan, robot_pose, robot_vel, goal, person_xy, person_vel, params: PlannerParams,
                    person_pred=None):
    """:func:`plan_step` for ``B`` episodes at once.

    Args as :func:`plan_step` with a leading batch axis: ``plan`` poses
    ``(B, K, 3)`` / dts ``(B, K - 1)``, ``robot_pose`` / ``goal`` ``(B, 3)``,
    ``robot_vel`` / ``person_xy`` / ``person_vel`` ``(B, 2)``, ``person_pred``
    ``(B, H, 2)`` or None.  Returns ``cmd`` ``(B, 2)`` and the new ``Plan``.
    Same result as ``jax.vmap(plan_step)`` to float rounding (tested); the
    episodes run as the trailing "lane" axis (module docstring).
    """
    robot_pose = _float(robot_pose)
    if robot_pose.ndim != 2 or robot_pose.shape[-1] != 3:
        raise ValueError(f"plan_step_batch: robot_pose must have shape (B, 3), got {robot_pose.shape}")
    dtype = robot_pose.dtype
    B = robot_pose.shape[0]
    fn = "plan_step_batch"
    robot_vel = _check("robot_vel", robot_vel, (B, 2), fn)
    goal = _check("goal", goal, (B, 3), fn)
    person_xy = _check("person_xy", person_xy, (B, 2), fn)
    person_vel = _check("person_vel", person_vel, (B, 2), fn)
    K = params.n_poses
    if plan.poses.shape != (B, K, 3) or plan.dts.shape != (B, K - 1):
        raise ValueError(
            f"{fn}: plan has poses {plan.poses.shape} / dts {plan.dts.shape}, "
            f"expected ({B}, {K}, 3) / ({B}, {K - 1}) for params.n_poses={K}"
        )
    if person_pred is not None:
        person_pred = _float(person_pred)
        if person_pred.ndim != 3 or person_pred.shape[0] != B or person_pred.shape[-1] != 2 or person_pred.shape[1] < 1:
            raise ValueError(f"{fn}: person_pred must have shape (B, H, 2), got {person_pred.shape}")
    c = _ctx_lanes(robot_vel, goal, person_xy, person_vel, person_pred, dtype)
    r = robot_pose.T
    (v, w), band = _plan_step_lanes(_band_lanes(plan, dtype), (r[0], r[1], r[2]), c, params)
    return jnp.stack([v, w], -1), _band_plan(band)


def _plan_step_one(
    plan: Plan,
    robot_pose,
    robot_vel,
    goal,
    person_xy,
    person_vel,
    params: PlannerParams,
    person_pred=None,
):
    """:func:`plan_step` for one episode as a batch of one lane (what the wrappers below call)."""
    fn = "plan_step"
    robot_pose = _check("robot_pose", robot_pose, (3,), fn)
    robot_vel = _check("robot_vel", robot_vel, (2,), fn)
    goal = _check("goal", goal, (3,), fn)
    person_xy = _check("person_xy", person_xy, (2,), fn)
    person_vel = _check("person_vel", person_vel, (2,), fn)
    K = params.n_poses
    if plan.poses.shape != (K, 3) or plan.dts.shape != (K - 1,):
        raise ValueError(
            f"{fn}: plan has poses {plan.poses.shape} / dts {plan.dts.shape}, "
            f"expected ({K}, 3) / ({K - 1},) for params.n_poses={K}"
        )
    if person_pred is not None:
        person_pred = _float(person_pred)
        if person_pred.ndim != 2 or person_pred.shape[-1] != 2 or person_pred.shape[0] < 1:
            raise ValueError(f"{fn}: person_pred must have shape (H, 2), got {person_pred.shape}")
        person_pred = person_pred[None]
    plan1 = jax.tree_util.tree_map(lambda a: a[None], plan)
    cmd, new = plan_step_batch(plan1, robot_pose[None], robot_vel[None], goal[None], person_xy[None],
                               person_vel[None], params, person_pred)
    return cmd[0], jax.tree_util.tree_map(lambda a: a[0], new)


def _broadcast(args, batched, size):
    return jax.tree_util.tree_map(lambda a, b: a if b else jnp.broadcast_to(a, (size,) + jnp.shape(a)),
                                  tuple(args), tuple(batched))


def _merged(fn):
    """``fn`` (arguments with a leading batch axis) as a ``custom_vmap`` function whose ``vmap`` folds the
    mapped axis into that batch axis (nested maps, e.g. over seeds and episodes, stay one lanes axis)."""
    g = jax.custom_batching.custom_vmap(fn)

    @g.def_vmap
    def _(size, in_batched, *args):
        flat = jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), _broadcast(args, in_batched, size))
        out = jax.tree_util.tree_map(lambda a: a.reshape((size, -1) + a.shape[1:]), g(*flat))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return g


@functools.lru_cache(maxsize=64)
def _vmappable_step(params: PlannerParams, with_pred: bool):
    """:func:`plan_step` on ``args = (plan, robot_pose, robot_vel, goal, person_xy, person_vel[, person_pred])``
    whose ``vmap`` is :func:`plan_step_batch` (episodes as lanes; a further ``vmap`` folds into the same
    lanes) and whose reverse-mode derivative is that of the same code (a ``custom_vjp`` around a
    ``custom_vmap``, both rules on lanes)."""

    def split(args):
        return args[:6], (args[6] if with_pred else None)

    def one(*args):
        ep, pred = split(args)
        return _plan_step_one(*ep, params, pred)

    def batch(*args):
        ep, pred = split(args)
        return plan_step_batch(*ep, params, person_pred=pred)

    batch_m = _merged(batch)
    # the pullback of the batch: the arguments, then the output's cotangent, one per episode
    batch_vjp_m = _merged(lambda *a: jax.vjp(batch, *a[:-1])[1](a[-1]))
    mapped = jax.custom_batching.custom_vmap(one)

    @mapped.def_vmap
    def _(size, in_batched, *args):
        out = batch_m(*_broadcast(args, in_batched, size))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    @jax.custom_batching.custom_vmap
    def pullback(args, ct):
        return jax.vjp(one, *args)[1](ct)

    @pullback.def_vmap
    def _(size, in_batched, args, ct):
        ct = jax.tree_util.tree_map(lambda a, b: a if b else jnp.broadcast_to(a, (size,) + jnp.shape(a)), ct, in_batched[1])
        grads = batch_vjp_m(*_broadcast(args, in_batched[0], size), ct)
        # one cotangent per mapped element, also for an argument they share (JAX sums those)
        return grads, jax.tree_util.tree_map(lambda _: True, grads)

    step = jax.custom_vjp(lambda *args: mapped(*args))
    step.defvjp(lambda *args: (mapped(*args), args), pullback)
    return step


def plan_step(
    plan: Plan,
    robot_pose,
    robot_vel,
    goal,
    person_xy,
    person_vel,
    params: PlannerParams,
    person_pred=None,
):
    """One planning cycle: warm start, LM iterations, command for now.

    Args:
      plan: the previous :class:`Plan` (from :func:`plan_init` or the last
        call); its ``K`` must equal ``params.n_poses``.
      robot_pose: ``(3,)`` current robot pose (x, y m; theta rad), world.
      robot_vel: ``(2,)`` current robot (v m/s, w rad/s).
      goal: ``(3,)`` goal pose (x, y m; theta rad), world.
      person_xy: ``(2,)`` person position, m, world.
      person_vel: ``(2,)`` person velocity, m/s, world (constant-velocity
        prediction when ``person_pred`` is None).
      params: :class:`PlannerParams`.
      person_pred: optional ``(H, 2)`` predicted person positions at times
        ``k * params.ref_dt`` for ``k = 1..H`` (the current one is
        ``person_xy``), held after the last one.

    Returns:
      ``(cmd, plan)``: ``cmd`` ``(2,)`` = (v m/s, w rad/s) from the first
      segment of the optimised band, clipped to the limits (zero if the
      solution is not finite), and the optimised band (warm start for the
      next call).  Many episodes: ``jax.vmap`` of this function (what the
      batched world does; it runs as :func:`plan_step_batch`, the episodes as
      lanes) or :func:`plan_step_batch` itself.

    Differentiable in reverse mode (``jax.grad`` / ``jax.vjp``, also under
    ``vmap``); forward mode (``jax.jvp``, ``jax.jacfwd``) is not available
    (the lanes mapping under ``vmap`` is a custom rule).
    """
    args = (plan, robot_pose, robot_vel, goal, person_xy, person_vel) + (() if person_pred is None else (person_pred,))
    return _vmappable_step(params, person_pred is not None)(*args)


def plan_cost(plan: Plan, robot_vel, goal, person_xy, person_vel, params: PlannerParams, person_pred=None):
    """Total cost (sum of squared weighted residuals) of ``plan`` (one episode); scalar."""
    dtype = _float(plan.poses).dtype
    pred = None if person_pred is None else _float(person_pred)[None]
    c = _ctx_lanes(_float(robot_vel)[None], _float(goal)[None], _float(person_xy)[None], _float(person_vel)[None],
                   pred, dtype)
    band = _band_lanes(jax.tree_util.tree_map(lambda a: a[None], plan), dtype)
    return _plan_cost_lanes(*band, c, params)[0]


def plan_velocities(plan: Plan):
    """Per-segment ``(v, w)`` of a band, ``(..., K - 1, 2)`` m/s, rad/s (any leading batch axes)."""
    P = jnp.moveaxis(jnp.asarray(plan.poses), -2, 0)  # (K, ..., 3)
    DT = jnp.moveaxis(jnp.asarray(plan.dts), -1, 0)
    v, w, _ = _segment_vel(P[..., 0], P[..., 1], P[..., 2], DT)
    return jnp.moveaxis(jnp.stack([v, w], -1), 0, -2)
