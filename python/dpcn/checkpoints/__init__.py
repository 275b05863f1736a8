"""Checkpoints shipped with the package, so the full planner runs without training.

``INTENTION``: the trained ``small`` intention network for one-shot MAPF, on the paper's
heuristic channels (stage 1; docs/training.md says how it was made and with which
command). ``INTENTION_LIFELONG``: the network for lifelong MAPF, trained on guided
heuristic channels (guided PIBT's imitation); ``--policy learned`` runs it in lifelong
runs. ``INTENTION_ONESHOT``: a one-shot network on guided heuristic channels (LaCAM's
imitation), run by ``--policy checkpoint:oneshot``. ``PNSE``: the pointer network
trained on top of the one-shot network (stage 2).
"""

from pathlib import Path

HERE = Path(__file__).parent
INTENTION = HERE / "intention_small.pt"
INTENTION_LIFELONG = HERE / "intention_lifelong.pt"
INTENTION_ONESHOT = HERE / "intention_oneshot.pt"
PNSE = HERE / "pnse.pt"

#: `--policy checkpoint:NAME`: the shipped intention networks by name.
SHIPPED = {"small": INTENTION, "lifelong": INTENTION_LIFELONG, "oneshot": INTENTION_ONESHOT}


def shipped_intention(lifelong: bool = False) -> Path:
    """The shipped intention network of a setting: the lifelong one in lifelong MAPF
    where the package has it, the one-shot one otherwise."""
    if lifelong and INTENTION_LIFELONG.is_file():
        return INTENTION_LIFELONG
    return INTENTION
