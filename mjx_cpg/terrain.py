"""The paper's workspace (Fig. 3) as numbers: pure geometry, below the model that builds it
(robot.py) and the world that walks it (world.py, which exports it as world.WORKSPACE)."""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Workspace:
    """The paper's workspace (Fig. 3), lengths along x in metres. Each part is several strides
    of the 5 cm/s gait (it walks about 4 cm per CPG period): 0.35 m of ascent is 8 periods."""

    start: float = 0.30  # flat, x in [-inf, start)
    ascent: float = 0.35  # horizontal length of the 10-degree ascent
    top: float = 0.30
    descent: float = 0.35
    angle_deg: float = 10.0
    width: float = 1.5  # the ramps' extent in y (the flat floor is infinite)
    finish_into_last_flat: float = 0.2  # the traverse is done 0.2 m into the last flat

    @property
    def rise(self) -> float:
        return self.ascent * math.tan(math.radians(self.angle_deg))

    @property
    def knots(self) -> tuple[tuple[float, float], ...]:
        """(x, height) of the surface's corners, from the start of the ascent to its end."""
        x0 = self.start
        x1, x2 = x0 + self.ascent, x0 + self.ascent + self.top
        x3 = x2 + self.descent
        return ((x0, 0.0), (x1, self.rise), (x2, self.rise), (x3, 0.0))

    @property
    def finish_x(self) -> float:
        return self.knots[-1][0] + self.finish_into_last_flat

    def crossed(self, farthest_x) -> bool:
        """Whether a walk crossed the workspace: its torso reached the finish line while the
        robot stood (`farthest_x`: metrics' farthest_x_m, which stops growing at a fall). A fall
        after the finish does not undo the crossing."""
        return bool(float(farthest_x) >= self.finish_x)


WORKSPACE = Workspace()
