"""Data-parallel training under ``torchrun``: each rank collects from its own envs and
DistributedDataParallel averages the gradients, so every rank holds the same weights.

Without ``torchrun`` (``WORLD_SIZE`` unset or 1) everything here is a no-op and the
trainers run exactly as in one process. The backend is gloo on the CPU; with ``--device
cuda`` rank r trains on its node's GPU r (LOCAL_RANK), nccl for the gradients and gloo for
the small decisions the ranks share.

    torchrun --nproc_per_node 2 -m dpcn.cli train intention --envs 8 ...

What differs per rank is only the experience: rank r builds its envs from seed
``seed + RANK_SEED_STRIDE * r`` and samples actions from its own stream. Decisions that
must agree across ranks (imitation or PPO this iteration, when to stop) come from the
shared seed or from rank 0, since a rank that takes another branch would wait forever
in the gradient all-reduce.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

#: Rank r's env seed is seed + RANK_SEED_STRIDE * r (far from the seeds users pick).
RANK_SEED_STRIDE = 1_000_003


@dataclass(frozen=True)
class Ranks:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        """Rank 0 writes metrics, checkpoints and the progress bar."""
        return self.rank == 0

    def seed(self, seed: int) -> int:
        return seed + RANK_SEED_STRIDE * self.rank


def setup(device: torch.device | None = None) -> tuple[Ranks, torch.device]:
    """Join the process group torchrun describes in the environment (if any); returns
    the ranks and this rank's device (``cuda`` without an index: the rank's own GPU)."""
    device = device or torch.device("cpu")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Ranks(), device
    if device.type == "cuda" and device.index is None:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    if not dist.is_initialized():
        dist.init_process_group("cpu:gloo,cuda:nccl" if device.type == "cuda" else "gloo")
    return Ranks(dist.get_rank(), dist.get_world_size()), device


def wrap(module: nn.Module, ranks: Ranks, device: torch.device) -> nn.Module:
    """DDP around ``module`` when there are several ranks, the module itself otherwise."""
    if ranks.world == 1:
        return module
    ids = [device.index] if device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(module, device_ids=ids)


def agree(flag: bool, ranks: Ranks) -> bool:
    """Rank 0's value of ``flag`` on every rank (stop decisions taken on wall time)."""
    if ranks.world == 1:
        return flag
    t = torch.tensor([int(flag)])
    dist.broadcast(t, 0)
    return bool(t.item())


def all_true(flag: bool, ranks: Ranks) -> bool:
    """True on every rank when ``flag`` holds on every rank."""
    if ranks.world == 1:
        return flag
    t = torch.tensor([int(flag)])
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item())


def check_same_weights(module: nn.Module, ranks: Ranks) -> None:
    """Raise unless every rank ended with the same weights (DDP's invariant)."""
    if ranks.world == 1:
        return
    with torch.no_grad():
        total = torch.stack([p.double().sum() for p in module.parameters()]).sum()
    lo, hi = total.clone(), total.clone()
    dist.all_reduce(lo, op=dist.ReduceOp.MIN)
    dist.all_reduce(hi, op=dist.ReduceOp.MAX)
    if not torch.isclose(lo, hi, rtol=0, atol=1e-9):
        raise RuntimeError(f"ranks ended with different weights (sums {lo.item()} .. {hi.item()})")


def teardown(ranks: Ranks) -> None:
    if ranks.world > 1 and dist.is_initialized():
        dist.destroy_process_group()
