"""Which commands a robot driven by relative motions (CLIP-RT's deltas) executes in LeRobot's loops."""

from __future__ import annotations

from typing import Any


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

    def admits(self, action: Any) -> bool:
        if action is self._last or not self._observed:
            return False
        self._last, self._observed = action, False
        return True
