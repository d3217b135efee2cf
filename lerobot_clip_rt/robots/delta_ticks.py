"""Which commands a robot driven by relative motions (CLIP-RT's deltas) executes in LeRobot's loops."""

from __future__ import annotations

from typing import Any

import numpy as np

from lerobot_clip_rt.robots.config_clip_rt_tabletop import ACTION_NAMES, STATE_NAMES


class DeltaTicks:
    """One delta per control tick; a tick begins with ``get_observation`` (LeRobot observes, then acts).

    LeRobot's loops are written for absolute targets, which may be sent again at no cost. A delta
    sent again moves again, so these are not executed:

    * the same action object sent again (how LeRobot holds a robot still, in DAgger's pause);
    * further commands before the next observation (DAgger's smooth handover, which interpolates
      between absolute targets).
    """

    def __init__(self) -> None:
        self._last: Any = None
        self._observed = False

    def observed(self) -> None:
        self._observed = True

    def command(self, action: dict[str, Any], robot: object) -> np.ndarray | None:
        """The 8D delta to execute now, or None: a repeat, a second command in the tick, or a pose
        with the state's keys (lerobot-rollout returning to the start when it ends)."""
        if not action or set(action) <= set(STATE_NAMES) or action is self._last or not self._observed:
            return None
        missing = [name for name in ACTION_NAMES if name not in action]
        if missing:
            raise KeyError(f"{robot}: the action lacks {missing}; it needs {list(ACTION_NAMES)}")
        self._last, self._observed = action, False
        return np.array([action[name] for name in ACTION_NAMES], dtype=np.float64)
