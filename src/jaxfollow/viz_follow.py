"""Alias of :mod:`jaxfollow.viz.follow` (the follow-ahead plots), kept while callers move to ``jaxfollow.viz.follow``."""

from jaxfollow.viz.follow import plot_episode, plot_rollouts

__all__ = ["plot_episode", "plot_rollouts"]
