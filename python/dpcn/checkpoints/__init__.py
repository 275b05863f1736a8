"""Checkpoints shipped with the package, so the full planner runs without training.

``INTENTION``: the trained ``small`` intention network for one-shot MAPF (stage 1;
docs/training.md says how it was made and with which command). ``INTENTION_LIFELONG``:
the network for lifelong MAPF, trained on guided heuristic channels (guided PIBT's
imitation); ``--policy learned`` runs it in lifelong runs. ``PNSE``: the pointer network
trained on top of the one-shot network (stage 2).
"""

from pathlib import Path

HERE = Path(__file__).parent
INTENTION = HERE / "intention_small.pt"
INTENTION_LIFELONG = HERE / "intention_lifelong.pt"
PNSE = HERE / "pnse.pt"


def shipped_intention(lifelong: bool = False) -> Path:
    """The shipped intention network of a setting: the lifelong one in lifelong MAPF
    where the package has it, the one-shot one otherwise."""
    if lifelong and INTENTION_LIFELONG.is_file():
        return INTENTION_LIFELONG
    return INTENTION
