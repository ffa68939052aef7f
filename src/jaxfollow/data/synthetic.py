"""Procedural human motion (placeholder until the generator lands)."""
def synthetic(n_clips=8, seconds=20.0, seed=0, **kwargs):
    raise NotImplementedError("synthetic generator not written yet")
