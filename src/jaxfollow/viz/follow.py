"""Plots of follow-ahead episodes: robot (arrows) and person (triangles) paths, like thesis Fig. 3.8 / 3.10,
and, for a policy that predicts the person, the predicted hip paths (Fig. 3.11-3.13).

Built with matplotlib's object API (``matplotlib.figure.Figure``): no pyplot,
no backend chosen or switched.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jaxfollow.follow.clock import CONTROL_DT


def plot_episode(ax, robot: np.ndarray, person: np.ndarray, n: int | None = None, every: int = 3, title: str = "",
                 pred: np.ndarray | None = None, pred_every: int = 6):
    """Draw one episode on ``ax``.

    Args:
      robot: ``(T + 1, >= 3)`` robot states (x, y m, theta rad, ...).
      person: ``(T + 1, >= 3)`` person states (x, y m, heading rad, ...).
      n: number of steps that happened (the rest is not drawn); ``None`` = all.
      every: draw a marker every ``every`` steps.
      title: axis title.
      pred: optional ``(T, H, 2)`` person positions predicted at each step (world, m; a rollout's
        ``pred``), drawn every ``pred_every`` steps from the person's position then (green dashes).
    """
    robot, person = np.asarray(robot), np.asarray(person)
    if robot.ndim != 2 or person.ndim != 2 or robot.shape[1] < 3 or person.shape[1] < 3:
        raise ValueError(f"plot_episode: expected (T, >=3) robot and person states, got {robot.shape}, {person.shape}")
    k = robot.shape[0] if n is None else int(n) + 1
    r, p = robot[:k], person[:k]
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1, alpha=0.6)
    ax.plot(r[:, 0], r[:, 1], "-", color="tab:blue", lw=1, alpha=0.6)
    idx = np.arange(0, k, max(int(every), 1))
    for i in idx:  # person: triangles pointing along the heading
        ax.plot(p[i, 0], p[i, 1], marker=(3, 0, math.degrees(p[i, 2]) - 90.0), ms=7, color="tab:orange", alpha=0.4 + 0.6 * i / max(k - 1, 1), ls="none")
    ax.quiver(r[idx, 0], r[idx, 1], np.cos(r[idx, 2]), np.sin(r[idx, 2]), color="tab:blue", angles="xy",
              scale_units="xy", scale=3.0, width=0.006, alpha=0.9)
    if pred is not None:
        pr = np.asarray(pred)
        if pr.ndim != 3 or pr.shape[-1] != 2:
            raise ValueError(f"plot_episode: pred must be (T, H, 2) positions, got {pr.shape}")
        for i in range(0, min(k - 1, pr.shape[0]), max(int(pred_every), 1)):
            path = np.concatenate([p[i : i + 1, :2], pr[i]], 0)
            ax.plot(path[:, 0], path[:, 1], "--", color="tab:green", lw=0.9, alpha=0.8)
    ax.plot(r[0, 0], r[0, 1], "o", color="tab:blue", ms=4)
    ax.plot(p[0, 0], p[0, 1], "o", color="tab:orange", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)


def plot_rollouts(rollouts: dict, path: str, episode: int = 0, cols: int = 3, suptitle: str = "",
                  max_panels: int | None = 12) -> str:
    """One panel per setting from ``evaluate(..., return_rollouts=True)``'s rollouts; saves ``path`` (PNG).

    ``max_panels``: at most this many settings, the first ones (the title then says how many of
    how many); ``None``: all.  Returns the path written.
    """
    if not rollouts:
        raise ValueError("plot_rollouts: no rollouts")
    names = list(rollouts)
    cap = len(names) if max_panels is None else max(int(max_panels), 1)
    shown = f"first {cap} of {len(names)} settings; " if len(names) > cap else ""
    names = names[:cap]
    cols = min(cols, len(names))
    rows = int(math.ceil(len(names) / cols))
    fig = Figure(figsize=(3.2 * cols, 3.0 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names):
        ro = rollouts[name]
        n = int(np.asarray(ro["valid"])[episode].sum())
        pred = ro["pred"][episode] if "pred" in ro else None
        plot_episode(ax, ro["robot"][episode], ro["person"][episode], n=n, title=name, pred=pred)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    if suptitle:
        legend = "robot: arrows, person: triangles" + (", predicted: green dashes" if "pred" in rollouts[names[0]] else "")
        fig.suptitle(f"{suptitle}  ({shown}{legend})", fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _view(rollout: dict, episode: int, n: int, margin: float = 1.0):
    """``(lo (2,), hi (2,))`` m: the box around robot, person and goal over an episode's ``n`` steps, plus ``margin``."""
    pts = [np.asarray(rollout[k][episode])[: n + 1, :2] for k in ("robot", "person")]
    if "goal" in rollout:
        pts.append(np.asarray(rollout["goal"][episode])[:n])
    return np.min([q.min(0) for q in pts], 0) - margin, np.max([q.max(0) for q in pts], 0) + margin


def replay_gif(rollout: dict, path: str, episode: int = 0, joints: np.ndarray | None = None,
               fps: float = 1 / CONTROL_DT, title: str = "", trail: int = 15, size: float = 4.0) -> str:
    """One episode as an animated GIF, a frame per control step (top view, world metres).

    Each frame: the person (orange triangle along the heading, the last ``trail`` steps of its path
    and, given ``joints``, the body's bones seen from above), the policy's predicted hip path (green
    dashes, a rollout's ``pred``), the robot (blue arrow and path), its goal (black cross, ``goal``)
    and the optimiser's planned band (blue dots, ``band``).  The view is the square around the whole
    episode (:func:`_view`), the same in every frame; one figure is drawn again per frame.

    Args:
      rollout: one setting's rollouts from ``follow.evaluate(..., return_rollouts=True)``.
      path: the ``.gif`` to write (folders made).
      episode: which episode of the setting.
      joints: optional ``(T + 1, 17, 3)`` body of the person (the scenario's ``joints``), world, m.
      fps: frames a second of the GIF (5: the world's control rate, real time).
      title: text above every frame (the step's time and distance follow it).
      trail: steps of path drawn behind robot and person.
      size: figure size, inches.

    Returns:
      ``path``; the GIF has one frame per step the episode lasted.
    """
    from matplotlib.collections import LineCollection
    from PIL import Image

    from jaxfollow import skeleton

    robot, person = np.asarray(rollout["robot"][episode]), np.asarray(rollout["person"][episode])
    n = int(np.asarray(rollout["valid"])[episode].sum())
    if n < 1:
        raise ValueError("replay_gif: the episode has no steps")
    pred = rollout.get("pred")
    goal, band = rollout.get("goal"), rollout.get("band")
    dist = np.asarray(rollout["distance"][episode])
    lo, hi = _view(rollout, episode, n)
    half = float(np.max(hi - lo)) / 2.0
    centre = (lo + hi) / 2.0
    fig = Figure(figsize=(size, size), dpi=80)
    canvas = FigureCanvasAgg(fig)  # this figure's own raster canvas: no backend switched
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.tick_params(labelsize=6)
    person_path, = ax.plot([], [], "-", color="tab:orange", lw=1, alpha=0.6)
    robot_path, = ax.plot([], [], "-", color="tab:blue", lw=1, alpha=0.6)
    bones = ax.add_collection(LineCollection([], colors="tab:orange", linewidths=1.2))
    person_mark, = ax.plot([], [], ms=7, alpha=0.7, color="tab:orange", ls="none")
    pred_line, = ax.plot([], [], "--", color="tab:green", lw=1.2)
    band_dots, = ax.plot([], [], ".", color="tab:blue", ms=4, alpha=0.6)
    goal_mark, = ax.plot([], [], "x", color="black", ms=8, mew=2)
    arrow = ax.quiver([robot[0, 0]], [robot[0, 1]], [1.0], [0.0], color="tab:blue", angles="xy",
                      scale_units="xy", scale=2.5, width=0.012)
    heading = ax.set_title(title, fontsize=8)
    fig.tight_layout()  # once: every frame keeps this layout
    child = [c for c, _ in skeleton.BONES]
    parent = [q for _, q in skeleton.BONES]
    frames = []
    for t in range(n):
        a = max(0, t - trail)
        person_path.set_data(person[a : t + 1, 0], person[a : t + 1, 1])
        robot_path.set_data(robot[a : t + 1, 0], robot[a : t + 1, 1])
        if joints is not None and t < len(joints):
            j = np.asarray(joints[t])[:, :2]
            bones.set_segments(np.stack([j[child], j[parent]], 1))
        else:
            bones.set_segments([])
        person_mark.set_data([person[t, 0]], [person[t, 1]])
        person_mark.set_marker((3, 0, math.degrees(person[t, 2]) - 90.0))
        if pred is not None:
            pr = np.concatenate([person[t : t + 1, :2], np.asarray(pred[episode][t])], 0)
            pred_line.set_data(pr[:, 0], pr[:, 1])
        if band is not None:
            b = np.asarray(band[episode][t])
            band_dots.set_data(b[:, 0], b[:, 1])
        if goal is not None:
            g = np.asarray(goal[episode][t])
            goal_mark.set_data([g[0]], [g[1]])
        arrow.set_offsets([[robot[t, 0], robot[t, 1]]])
        arrow.set_UVC([math.cos(robot[t, 2])], [math.sin(robot[t, 2])])
        heading.set_text(f"{title}  t = {(t + 1) * CONTROL_DT:.1f} s, {dist[t]:.2f} m".strip())
        canvas.draw()
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]).convert("P", palette=Image.ADAPTIVE))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0)
    return path


_HTML = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>%(title)s</title>
<style>body{font:13px sans-serif;margin:12px}canvas{border:1px solid #ccc}</style></head>
<body><h3>%(title)s</h3><canvas id="view" width="%(px)d" height="%(px)d"></canvas><br>
<button id="play">pause</button> <input id="slider" type="range" min="0" max="0" value="0" style="width:60%%">
<span id="label"></span>
<p>person orange (body from above), predicted path green, robot blue with the optimiser's band, goal black.</p>
<script id="episode" type="application/json">%(data)s</script>
<script>
const ep = JSON.parse(document.getElementById("episode").textContent);
const cv = document.getElementById("view"), cx = cv.getContext("2d"), sl = document.getElementById("slider");
const span = Math.max(ep.hi[0] - ep.lo[0], ep.hi[1] - ep.lo[1]), W = cv.width;
const lo = [0, 1].map(i => (ep.lo[i] + ep.hi[i] - span) / 2);  // the episode centred in a square view
const X = p => (p[0] - lo[0]) / span * W, Y = p => W - (p[1] - lo[1]) / span * W;
sl.max = ep.n - 1;
function line(pts, colour, width, dash) {
  cx.strokeStyle = colour; cx.lineWidth = width; cx.setLineDash(dash || []); cx.beginPath();
  pts.forEach((p, i) => i ? cx.lineTo(X(p), Y(p)) : cx.moveTo(X(p), Y(p))); cx.stroke(); cx.setLineDash([]);
}
function arrow(p, colour) {
  const a = p[2], r = 9;
  cx.fillStyle = colour; cx.beginPath();
  cx.moveTo(X(p) + r * Math.cos(a), Y(p) - r * Math.sin(a));
  cx.lineTo(X(p) + r * Math.cos(a + 2.5), Y(p) - r * Math.sin(a + 2.5));
  cx.lineTo(X(p) + r * Math.cos(a - 2.5), Y(p) - r * Math.sin(a - 2.5)); cx.fill();
}
function draw(t) {
  cx.clearRect(0, 0, W, W);
  const a = Math.max(0, t - ep.trail);
  line(ep.person.slice(a, t + 1), "#ff7f0e", 1.5); line(ep.robot.slice(a, t + 1), "#1f77b4", 1.5);
  if (ep.joints) ep.bones.forEach(b => line([ep.joints[t][b[0]], ep.joints[t][b[1]]], "#ff7f0e", 2));
  if (ep.pred) line([ep.person[t]].concat(ep.pred[t]), "#2ca02c", 2, [6, 4]);
  if (ep.band) ep.band[t].forEach(q => { cx.fillStyle = "#1f77b4"; cx.fillRect(X(q) - 2, Y(q) - 2, 4, 4); });
  if (ep.goal) { const g = ep.goal[t]; line([[g[0] - .12, g[1] - .12], [g[0] + .12, g[1] + .12]], "#000", 2);
                 line([[g[0] - .12, g[1] + .12], [g[0] + .12, g[1] - .12]], "#000", 2); }
  arrow(ep.person[t], "#ff7f0e"); arrow(ep.robot[t], "#1f77b4");
  document.getElementById("label").textContent = `t = ${((t + 1) * ep.dt).toFixed(1)} s, ${ep.distance[t].toFixed(2)} m`;
  sl.value = t;
}
let t = 0, playing = true;
document.getElementById("play").onclick = e => { playing = !playing; e.target.textContent = playing ? "pause" : "play"; };
sl.oninput = () => { t = +sl.value; draw(t); };
draw(0);
setInterval(() => { if (playing) { t = (t + 1) %% ep.n; draw(t); } }, 1000 * ep.dt);
</script></body></html>
"""


def replay_html(rollout: dict, path: str, episode: int = 0, joints: np.ndarray | None = None, title: str = "",
                trail: int = 15, dt: float = CONTROL_DT, px: int = 520) -> str:
    """One episode as a self-contained HTML page (no network): a canvas that plays the steps in real time,
    with a slider and pause; what it draws is :func:`replay_gif`'s.  The episode's data sit in the page as
    JSON (``<script id="episode">``: ``n`` steps, ``robot``, ``person``, optional ``pred``, ``goal``,
    ``band``, ``joints`` (x, y of each joint) and ``bones``).  Returns ``path``."""
    import html
    import json

    from jaxfollow import skeleton

    n = int(np.asarray(rollout["valid"])[episode].sum())
    if n < 1:
        raise ValueError("replay_html: the episode has no steps")
    r = np.asarray(rollout["robot"][episode])[:n, :3]
    p = np.asarray(rollout["person"][episode])[:n, :3]
    data = {"n": n, "dt": dt, "trail": int(trail), "robot": r.round(3).tolist(), "person": p.round(3).tolist(),
            "distance": np.asarray(rollout["distance"][episode])[:n].round(3).tolist(),
            "bones": [list(b) for b in skeleton.BONES]}
    for key in ("pred", "goal", "band"):
        if key in rollout:
            data[key] = np.asarray(rollout[key][episode])[:n].round(3).tolist()
    lo, hi = _view(rollout, episode, n)
    data["lo"], data["hi"] = lo.round(3).tolist(), hi.round(3).tolist()
    if joints is not None:
        data["joints"] = np.asarray(joints)[:n, :, :2].round(3).tolist()
    text = _HTML % {"title": html.escape(title or "follow-ahead episode"), "px": int(px),
                    "data": json.dumps(data).replace("</", "<\\/")}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path
