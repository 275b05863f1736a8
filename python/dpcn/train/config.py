"""Hyperparameters of both training stages, one dataclass each (as CleanRL's Args), on
one base of the fields every trainer has.

Kept apart from the trainers so that the CLI can build its flags without importing torch.
Each field's docstring is its --help text (read by tyro, as CleanRL's Args), one line:
tyro keeps a docstring's line breaks. A subclass that only changes a default re-declares
the field without a docstring and keeps the base's. docs/training.md says more.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, TypeVar

from dpcn.argtypes import THREADS_DEFAULT


@dataclass
class TrainArgs:
    """What every trainer takes: the envs it plays in, the optimizer's step, the budget,
    and where its metrics and checkpoints go."""

    seed: int = 0
    """seed of instances, sampling and initial weights"""
    envs: int = 16
    """parallel envs (Table D1)"""
    agents: int = 8
    """agents per env (Table D1)"""
    map: str = "training"
    """instance source: training (the paper's sampler), training-mixed, training-structured,
    training-small (POGEMA-scale mazes and random maps), or random:HxW:DENSITY"""
    episode_steps: int = 256
    """step limit of a training episode (Table D1)"""
    time_limit_min: float = 0.0
    """stop after this many minutes of wall time (0: no limit; goes on after --resume)"""
    learning_rate: float = 1e-3
    """Adam step size"""
    gamma: float = 0.95
    """discount (stage 2: of the team return, eq. C3)"""
    blocking: bool = True
    """include the block term of the reward"""
    threads: int = THREADS_DEFAULT
    """worker threads of the Rust core (0: one per CPU core; results do not depend on it)"""
    torch_threads: int = 1
    """threads for torch (on 2 cores, one each for engine and torch is fastest)"""
    checkpoint_every: int = 50
    """iterations (stage 1) or updates (stage 2) between checkpoints"""
    out: str = "runs/train"
    """directory for metrics.csv, args.json and checkpoints"""
    resume: str = ""
    """checkpoint of this stage to go on from: weights, counters, elapsed time (docs/training)"""
    teacher: Literal["pibt", "lacam"] = "pibt"
    """labels imitation / the PNSE warm start: pibt (fast, incomplete), lacam (complete)"""
    teacher_nodes: int = 5000
    """LaCAM teacher's node budget per plan (not a time limit: labels follow the seed)"""


@dataclass
class PPOArgs(TrainArgs):
    learning_rate: float = 2e-3
    """Adam step size (the paper's 1e-5 is for SCRIMP-sized nets and 3e7 steps)"""
    out: str = "runs/intention"
    size: str = "small"
    """network size: small (default, CPU) or paper (SCRIMP's widths)"""
    rollout_steps: int = 64
    """timesteps per env per iteration (the truncated-BPTT window)"""
    total_agent_steps: int = 2_000_000
    """stop after this many agent-steps of experience"""
    gae_lambda: float = 0.95
    """GAE's lambda"""
    clip_coef: float = 0.2
    """PPO's ratio clip"""
    ent_coef: float = 0.01
    """weight of the entropy bonus"""
    vf_coef: float = 0.5
    """weight of the value loss"""
    max_grad_norm: float = 1.0
    """gradient norm clip"""
    update_epochs: int = 2
    """passes over each rollout"""
    minibatches: int = 2
    """minibatches of envs per time window"""
    bptt: int = 16
    """timesteps per gradient step, replayed from the recurrent state stored at its start"""
    imitation_share: float = 0.7
    """fraction of iterations that imitate the PIBT expert (0: plain PPO)"""
    il_coef: float = 0.0
    """PPO iterations: weight of the teacher's cross-entropy kept as an auxiliary loss"""
    imitation_drive: Literal["expert", "policy", "mixed"] = "expert"
    """who moves in imitation: expert (cloning), policy (DAgger), mixed (by --dagger-share)"""
    dagger_share: float = 0.25
    """with --imitation-drive mixed: share of imitation iterations the student drives"""
    agent_ladder: str = ""
    """comma list of team sizes the envs take in turn (e.g. 8,16,32,64), over --agents"""
    map_mix: str = ""
    """comma list of sources (over --map), crossed with --agent-ladder's team sizes"""
    init: str = ""
    """checkpoint to start from (weights only), e.g. to fine-tune with PPO"""
    collect_engine: Literal["auto", "native", "torch"] = "auto"
    """the forward when collecting: native (Rust, small size), torch; auto: native if it can"""
    lifelong: bool = False
    """lifelong MAPF: a new goal on each arrival, episodes last --episode-steps (teacher pibt)"""
    guidance: Literal["distance", "guide"] = "distance"
    """heuristic channels: distance (the paper's) or guide (along congestion-aware guide paths)"""
    device: str = "cpu"
    """torch device of the network and its updates: cpu, cuda or cuda:N (collects on the CPU)"""


@dataclass
class ReinforceArgs(TrainArgs):
    checkpoint_every: int = 25
    out: str = "runs/pnse"
    intention: str = ""
    """intention checkpoint to freeze ('': the shipped one; greedy: no network, zero c_i)"""
    total_updates: int = 200
    """updates, each one episode in every env"""
    baseline: Literal["none", "mean"] = "none"
    """none (eq. C6 as written) or mean (subtract the batch mean weight)"""
    warm_start_updates: int = 0
    """supervised updates before REINFORCE: target winner = the member the teacher moves"""
    teacher: Literal["pibt", "lacam"] = "lacam"
    width: int = 64
    """PNSE member embedding width"""


class ArgsError(ValueError):
    """A hyperparameter or --config file a trainer refuses (the CLI prints one line)."""


A = TypeVar("A", bound=TrainArgs)

CONFIG_HELP = (
    "--config FILE.json sets fields from a JSON object of field names (as in a run's "
    "args.json); flags given on the command line win."
)


def from_cli(cls: type[A], argv: list[str], prog: str, description: str) -> A:
    """`cls` from command-line flags (tyro: one flag per field, its help the field's
    docstring), starting from the values of `--config FILE.json` when given."""
    import argparse

    import tyro

    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", default=None)
    known, rest = pre.parse_known_args(argv)
    default = cls()
    if known.config:
        from dpcn.eval.results import parse_json_bounded

        with open(known.config, "rb") as fh:
            data = fh.read()
        try:
            from_file = parse_json_bounded(data.decode("utf-8"))
        except ValueError as e:  # UnicodeDecodeError and JSONDecodeError included
            raise ArgsError(f"--config {known.config}: not JSON: {e}") from None
        if not isinstance(from_file, dict):
            raise ArgsError(f"--config {known.config}: expected a JSON object of fields")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(from_file) - names
        if unknown:
            raise ArgsError(f"--config {known.config}: unknown fields {sorted(unknown)}")
        default = dataclasses.replace(default, **from_file)
    return tyro.cli(
        cls, args=rest, prog=prog, description=f"{description}\n\n{CONFIG_HELP}", default=default
    )
