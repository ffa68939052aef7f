"""The embedded procedural motion generator (thesis §2.1.2, §3.2.2.4): the public names of
:mod:`jaxfollow.data.procedural`, where it is built and documented.

``jaxfollow.data.synthetic`` is bound to the function :func:`synthetic`; import
the other names from this module (``from jaxfollow.data.synthetic import KINDS``).
"""

from jaxfollow.data.procedural import (
    KINDS,
    SPEED_RANGE,
    WALKING_KINDS,
    synthetic,
    synthetic_along_paths,
    synthetic_with_info,
)

__all__ = ["KINDS", "WALKING_KINDS", "SPEED_RANGE", "synthetic", "synthetic_with_info", "synthetic_along_paths"]
