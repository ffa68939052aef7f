"""Figures: motion (skeletons, windows, horizon curves) and following (episodes, rollouts), side by side.

``from jaxfollow import viz``: the motion plots at the top (``viz.plot_windows``,
``viz.plot_clips``, ...; :mod:`jaxfollow.viz.motion`) and the follow-ahead
plots as ``viz.follow`` (:mod:`jaxfollow.viz.follow`).  Every function builds a
``matplotlib.figure.Figure`` with the object API, so importing or plotting
never changes matplotlib's backend.
"""

from jaxfollow.viz import follow, motion
from jaxfollow.viz.motion import (
    COLORS,
    draw_skeleton,
    plot_clips,
    plot_end_poses,
    plot_hip_paths,
    plot_horizon_curves,
    plot_horizon_pair,
    plot_motion,
    plot_sample_paths,
    plot_windows,
)

__all__ = ["COLORS", "draw_skeleton", "follow", "motion", "plot_clips", "plot_end_poses", "plot_hip_paths",
           "plot_horizon_curves", "plot_horizon_pair", "plot_motion", "plot_sample_paths", "plot_windows"]
