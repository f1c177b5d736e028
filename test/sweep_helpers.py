"""Helpers for the sweep tests: a short base scenario and sweep files written to tmp_path."""

from __future__ import annotations

import textwrap
from pathlib import Path

# 1.2 s: a 0.5 s move from 60 to 80 deg with the payload unknown (the chapter-5 start)
BASE_SCENARIO = """\
name: short_move
duration: 1.2
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 1.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 80, duration: 0.5}
"""


def write_sweep(tmp_path: Path, body: str, base: str = BASE_SCENARIO) -> Path:
    """A sweep file (``scenario: base.yaml`` is prepended) next to the base scenario."""
    (tmp_path / "base.yaml").write_text(base)
    path = tmp_path / "sweep.yaml"
    path.write_text("scenario: base.yaml\n" + textwrap.dedent(body))
    return path
