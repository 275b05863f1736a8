"""Checkpoints shipped with the package, so the full planner runs without training.

``INTENTION``: the trained ``small`` intention network (stage 1; docs/training.md says
how it was made and with which command). ``PNSE``: the pointer network trained on top of
it (stage 2).
"""

from pathlib import Path

HERE = Path(__file__).parent
INTENTION = HERE / "intention_small.pt"
PNSE = HERE / "pnse.pt"
