"""The named choices a profile field takes and a command offers as a flag, each said once as a Literal.

Light on purpose (no pydantic, no numpy): ``controller.cli`` builds its parser before any command loads the
profile, and reads a flag's choices here (``typing.get_args``); ``controller.profile`` types its fields with them.
"""

from typing import Literal

SpeedReportRounding = Literal["nearest", "toward_zero"]  # how speed reports reach whole dm/s (quantised.RULES)
PoseMethod = Literal["pnp", "seed"]  # how a frame's hand pose is found (TrajectoryProfile.method)
Smoothing = Literal["ridge", "spline", "rts"]  # how the drawn path is smoothed (TrajectoryProfile.smoothing)
