"""Ctrl-C and SIGTERM stop a single long timestep, not only LaCAM's searches.

Lifelong guided PIBT on a large map with lazy distance fields spends its first timestep
in the guides' searches (every agent's guide is planned, many seconds for a few thousand
agents); before those read the stop flag, a signal waited for the whole timestep and a
process manager's SIGTERM was ignored. The run is a child process, so a regression
fails on the deadline instead of hanging the suite.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a real process, a few seconds

ROOT = Path(__file__).resolve().parents[1]

# 3,000 agents on an 800 x 800 map, the fields lazy under 64 MB: the first lifelong
# timestep of guided PIBT takes far longer than the second the test waits (were it to
# end first, the child prints "finished" and exits 0, and the test fails).
LONG_TIMESTEP = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
from dpcn.cli import signals_as_interrupts
from dpcn.env import DPCNEnv, EnvConfig
cfg = EnvConfig(map="random:800x800:0.1", agents=3000, envs=1, lifelong=True,
                max_steps=2, dist_memory=64 << 20)
env = DPCNEnv(cfg)
env.reset()  # the lazy fields' set-up (seconds)
with signals_as_interrupts("solve"):
    print("ready", flush=True)
    try:
        env.teacher_probs("pibt")  # one timestep of guided PIBT: the guides' searches
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_long_lifelong_timestep_at_once(sig):
    p = subprocess.Popen(
        [sys.executable, "-c", LONG_TIMESTEP],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # inside the timestep
    sent = time.perf_counter()
    p.send_signal(sig)
    try:
        out, err = p.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        pytest.fail(f"signal {sig.name} did not stop the timestep within 20 s")
    late = time.perf_counter() - sent
    assert p.returncode == 130 and "interrupted" in out, out + err
    assert late < 5.0, f"stopped {late:.1f} s after {sig.name}"
