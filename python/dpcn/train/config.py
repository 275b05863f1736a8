"""Hyperparameters of both training stages, one dataclass each (as CleanRL's Args).

Kept apart from the trainers so that the CLI can build its flags without importing torch.
Each field's docstring is its --help text.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PPOArgs:
    seed: int = 0
    """seed of instances, sampling and initial weights"""
    size: str = "small"
    """network size: small (default, CPU) or paper (SCRIMP's widths)"""
    envs: int = 16
    """parallel envs (Table D1)"""
    agents: int = 8
    """agents per env (Table D1)"""
    map: str = "training"
    """instance source: the training sampler, or random:HxW:DENSITY"""
    episode_steps: int = 256
    """step limit of a training episode (Table D1)"""
    rollout_steps: int = 64
    """timesteps per env per iteration (the truncated-BPTT window)"""
    total_agent_steps: int = 2_000_000
    """stop after this many agent-steps of experience"""
    time_limit_min: float = 0.0
    """stop after this many minutes of wall time (0: no limit)"""
    learning_rate: float = 2e-3
    """Adam step size (the paper's 1e-5 is for SCRIMP-sized nets and 3e7 steps)"""
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 1.0
    update_epochs: int = 2
    """passes over each rollout"""
    minibatches: int = 2
    """minibatches of envs per time window"""
    bptt: int = 16
    """timesteps replayed per gradient step, from the recurrent state stored at its start"""
    imitation_share: float = 0.7
    """fraction of iterations that imitate the PIBT expert (0: plain PPO)"""
    imitation_drive: str = "expert"
    """who moves during imitation: expert (behaviour cloning), policy (DAgger), or mixed
    (each imitation iteration drawn: the student drives with --dagger-share, else the
    teacher; most data from the teacher's own trajectories, as the DAgger notes advise)"""
    dagger_share: float = 0.25
    """with --imitation-drive mixed: the share of imitation iterations the student drives"""
    teacher: str = "pibt"
    """who labels imitation data: pibt (the core's PIBT expert, fast, incomplete) or lacam
    (the core's complete LaCAM, planned from the current positions with a plan cache)"""
    teacher_nodes: int = 5000
    """LaCAM teacher: configurations one plan may explore (a node budget, not a time
    limit, so labels stay a function of the seed); past it the teacher takes PIBT steps
    and re-tries 8 steps later"""
    agent_ladder: str = ""
    """comma list of team sizes given to the envs in turn (e.g. 8,16,32,64), overriding
    --agents: every batch mixes agent densities"""
    map_mix: str = ""
    """comma list of instance sources (e.g. random:40x40:0.3,training-mixed), overriding
    --map: env e gets source (e // len(ladder)) % len(mix), so every source meets every
    rung of --agent-ladder"""
    blocking: bool = True
    """include the block term of the reward"""
    threads: int = 1
    """threads for the Rust engine"""
    torch_threads: int = 1
    """threads for torch (on 2 cores, one each for engine and torch is fastest)"""
    checkpoint_every: int = 50
    """iterations between checkpoints"""
    out: str = "runs/intention"
    """directory for metrics.csv and checkpoints"""
    resume: str = ""
    """checkpoint to resume from (weights, optimizer, step counters)"""
    init: str = ""
    """checkpoint to start from (weights only), e.g. to fine-tune with PPO"""


@dataclass
class ReinforceArgs:
    intention: str = ""
    """intention checkpoint to freeze (default: the shipped one); "greedy": the built-in
    greedy policy (no network; PNSE then sees zero hidden states)"""
    seed: int = 0
    """seed of instances, sampling and initial weights"""
    envs: int = 16
    """parallel envs (Table D1)"""
    agents: int = 8
    """agents per env (Table D1)"""
    map: str = "training"
    """instance source: the training sampler, or random:HxW:DENSITY"""
    episode_steps: int = 256
    """step limit of a training episode"""
    total_updates: int = 200
    """updates, each one episode in every env"""
    time_limit_min: float = 0.0
    """stop after this many minutes of wall time (0: no limit)"""
    learning_rate: float = 1e-3
    """Adam step size"""
    gamma: float = 0.95
    """discount of the team return (eq. C3)"""
    baseline: str = "none"
    """none (eq. C6 as written) or mean (subtract the batch mean weight)"""
    warm_start_updates: int = 0
    """updates of supervised warm start before REINFORCE: in each conflict set, the
    member whose intention agrees with the teacher's next move is the target winner"""
    teacher: str = "lacam"
    """who labels the warm start: lacam (the core's complete planner, from the current
    positions, plan cache) or pibt"""
    teacher_nodes: int = 2000
    """LaCAM teacher: configurations one plan may explore (past it, PIBT steps)"""
    width: int = 64
    """PNSE member embedding width"""
    blocking: bool = True
    """include the block term of the reward"""
    threads: int = 1
    """threads for the Rust engine"""
    torch_threads: int = 1
    """threads for torch"""
    checkpoint_every: int = 25
    """updates between checkpoints"""
    out: str = "runs/pnse"
    """directory for metrics.csv and checkpoints"""
    resume: str = ""
    """PNSE checkpoint to continue from"""
