"""The follow-ahead world's two time steps, defined once (thesis §3.2.2; follow-notes.md).

* :data:`CONTROL_DT` — the control period: the world advances, a policy acts
  and the optimiser's command is the band's mean velocity over this long
  (0.2 s, 5 Hz).
* :data:`PREDICTION_DT` — the optimiser's reference interval between band
  poses, which is also the step of the person predictions handed to it
  (0.3 s, TEB's ``dt_ref`` in the published code).
"""

#: s, the control period (5 Hz)
CONTROL_DT: float = 0.2
#: s, the optimiser's reference interval and the step of person predictions handed to it
PREDICTION_DT: float = 0.3

__all__ = ["CONTROL_DT", "PREDICTION_DT"]
