"""Evaluation harness: the paper's suites (appendix D), metrics (docs/design.md, metrics),
runs through the batched env, JSON/CSV results, tables, plots, instance export and the
env throughput benchmark against POGEMA.

Modules: `suites` (suites as data, instances as a pure function of suite, setting,
index and seed), `metrics` (pure functions over per-instance records), `runner`
(drives `dpcn.env.DPCNEnv`), `results` (JSON, schema check, CSV), `report` (rich
tables beside the paper's figures), `plot` (Figs. D1-D4), `export` (.map/.scen),
`bench` (`dpcn bench env`), `curve` (learning curves: checkpoints of a training run
evaluated on fixed instances, `dpcn train curve`).
"""


class EvalError(Exception):
    """A user-facing evaluation error (bad suite, setting, missing map files...)."""


__all__ = ["EvalError"]
