"""The preset ``focal-plane-size``: the study's question as a curve, SuperBIT's scale to GigaBIT's."""
from __future__ import annotations

from pathlib import Path

from .spec import Axis

SUPERBIT_L_MM, GIGABIT_L_MM = 40.6, 150.0          # spec §2: FSC separation l
SUPERBIT_FIELD_MM, IMX811_FIELD_MM = (36.0, 24.0), (53.4, 40.0)   # spec §2 science fields (x, y)


def focal_plane_size(*, n: int = 8, scenarios_dir: Path | None = None) -> tuple[Path, list[Axis]]:
    """The study's question as a curve: on GigaBIT's optics (d, detectors, gain scale), the FSC separation
    l and the science field together from SuperBIT's scale (l = 40.6 mm, 36 x 24 mm) to GigaBIT's
    (l = 150 mm, the IMX811's 53.4 x 40 mm), in ``n`` zipped steps; FSC1 at +l/2, FSC2 at -l/2."""
    from ..study import SCENARIOS
    base = (scenarios_dir or SCENARIOS) / "gigabit_multi.yaml"
    u = [i / (n - 1) for i in range(n)]
    half = tuple(round(0.5 * (SUPERBIT_L_MM + f * (GIGABIT_L_MM - SUPERBIT_L_MM)), 6) for f in u)
    fx = tuple(round(SUPERBIT_FIELD_MM[0] + f * (IMX811_FIELD_MM[0] - SUPERBIT_FIELD_MM[0]), 6) for f in u)
    fy = tuple(round(SUPERBIT_FIELD_MM[1] + f * (IMX811_FIELD_MM[1] - SUPERBIT_FIELD_MM[1]), 6) for f in u)
    return base, [Axis("fsc1.position_y_mm", half), Axis("fsc2.position_y_mm", tuple(-h for h in half)),
                  Axis("optics_plant.science_extent_x_mm", fx), Axis("optics_plant.science_extent_y_mm", fy)]
