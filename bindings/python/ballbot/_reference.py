"""``ballbot.ReferenceFrame``: the frame a Jacobian or a frame acceleration is expressed in."""

from __future__ import annotations

import enum


class ReferenceFrame(str, enum.Enum):
    """Pinocchio's reference frames, for the ``reference`` argument of
    ``Model.frame_jacobian``, ``Model.frame_jacobian_time_variation`` and
    ``Model.frame_bias_acceleration``. Members are strings, so ``"LOCAL"`` (any case) works as
    well; so does ``pinocchio.ReferenceFrame.LOCAL`` (by its ``name``).

    * ``LOCAL``: the frame's own axes, linear part at the frame origin;
    * ``WORLD``: world axes, linear part at the world origin (the spatial velocity);
    * ``LOCAL_WORLD_ALIGNED`` (the default): world axes, linear part at the frame origin.
    """

    LOCAL = "LOCAL"
    WORLD = "WORLD"
    LOCAL_WORLD_ALIGNED = "LOCAL_WORLD_ALIGNED"

    def __str__(self) -> str:
        return self.value
