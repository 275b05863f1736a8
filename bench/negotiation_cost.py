"""Where DPCN's planning time goes: intention forward pass, negotiation (PNSE round
trips, or the fixed rule), and execution + next observation, per timestep.

Runs one evaluation setting with the shipped checkpoints in test mode, timing the three
phases of every timestep; prints mean ms per timestep, the shares, and rounds per step.

    python bench/negotiation_cost.py --setting 128a_40x40_d30 --instances 32
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from dpcn import _core
from dpcn.env import DPCNEnv, EnvConfig
from dpcn.eval.planner import RunOptions, make_policy, make_winner
from dpcn.eval.suites import build_instances, core_seed, get_suite, select_settings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--setting", default="128a_40x40_d30")
    ap.add_argument("--suite", default="ablation")
    ap.add_argument("--instances", type=int, default=32)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--winner", default="pnse")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    setting = select_settings(get_suite(args.suite), [args.setting], args.instances)[0]
    opt = RunOptions(suite=args.suite, policy="learned", winner=args.winner, threads=args.threads)
    instances = build_instances(args.suite, setting, 0, None)
    envs = min(args.envs, len(instances))
    cfg = EnvConfig(
        agents=setting.agents,
        envs=envs,
        max_steps=setting.max_steps,
        mode="test",
        threads=args.threads,
        episodes=len(instances),
    )
    env = DPCNEnv(cfg, sources=[_core.Source.instances(instances)] * envs)
    policy = make_policy(opt, env)
    winner = make_winner(opt, env, policy)
    env.reset(core_seed(args.suite, setting.name, 0))
    t_pol = t_neg = t_step = 0.0
    steps = rounds = done = 0
    while done < len(instances):
        t0 = time.perf_counter()
        probs, _ = policy.act(env)
        t1 = time.perf_counter()
        env.intend(probs)
        rounds += env.negotiate(winner)
        t2 = time.perf_counter()
        info = env.step(compute_rewards=False)[4]
        policy.reset_done(env.dones)
        t3 = time.perf_counter()
        t_pol, t_neg, t_step = t_pol + t1 - t0, t_neg + t2 - t1, t_step + t3 - t2
        steps += 1
        done += len(info["episodes"])
    total = t_pol + t_neg + t_step
    res = {
        "setting": setting.name,
        "winner": args.winner,
        "envs": envs,
        "timesteps": steps,
        "ms_per_timestep": total / steps * 1e3,
        "intention_ms": t_pol / steps * 1e3,
        "negotiation_ms": t_neg / steps * 1e3,
        "step_observe_ms": t_step / steps * 1e3,
        "negotiation_share": t_neg / total,
        "decision_rounds_per_timestep": rounds / steps,
    }
    for k, v in res.items():
        print(f"{k:30s} {v:.4f}" if isinstance(v, float) else f"{k:30s} {v}")
    if args.json:
        print(json.dumps(res))


if __name__ == "__main__":
    main()
