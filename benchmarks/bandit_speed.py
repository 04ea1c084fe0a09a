"""Speed of the obedient-bandit simulation (stage ``bandit``'s mobility study).

Simulates the four policies (epsilon-greedy, UCB1, PIU, PIU-ED) on the six mobility
scenarios of thesis fig. 3.6, ``--runs`` runs each of ``--steps`` steps, vectorised over
runs with numpy in this one process; then reduces them to the stage's summaries
(disappointment bands, slopes, adaptation times). Target: 1,000 runs x 500 steps x 4
policies x 6 scenarios in 3 s or less on two cores. Writes nothing.

Prints one readable line per repeat, then, as the last line, one JSON object with the
best (least) times: ``seconds`` is draws plus rollouts, ``summary_seconds`` the
reduction, ``total_seconds`` both.

Usage: python benchmarks/bandit_speed.py [--runs N] [--steps T] [--repeat K] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def _params(runs: int, steps: int, seed: int):
    from stages.bandit.params import BanditParams, MobilityParams

    # Keep the change and the drift at the thesis's share of the horizon (150 and 300 of 500).
    mobility = MobilityParams(steps=steps, change_step=max(1, steps * 3 // 10), drift_end_step=max(2, steps * 6 // 10),
                              slope_window=max(1, steps // 5))
    return BanditParams(seed=seed, runs=runs, mobility=mobility)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=1000, help="runs per scenario (default 1000)")
    parser.add_argument("--steps", type=int, default=500, help="decision steps per run (default 500; >= 10)")
    parser.add_argument("--repeat", type=int, default=3, help="timed repeats; the best is reported (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.steps < 10 or args.repeat < 1:
        parser.error("need --runs >= 1, --steps >= 10 and --repeat >= 1")

    from stages.bandit import metrics
    from stages.bandit.policies import POLICY_NAMES
    from stages.bandit.stage import simulate_mobility

    params = _params(args.runs, args.steps, args.seed)
    scenarios = len(params.mobility.scenarios)
    simulate_mobility(_params(8, args.steps, args.seed))  # warm-up: imports, first-call overheads
    best = {"seconds": float("inf"), "summary_seconds": float("inf"), "total_seconds": float("inf")}
    for k in range(args.repeat):
        started = time.perf_counter()
        env, rollouts = simulate_mobility(params)
        simulated = time.perf_counter()
        _, rows = metrics.mobility_figures(env, rollouts, params)
        done = time.perf_counter()
        times = {"seconds": simulated - started, "summary_seconds": done - simulated, "total_seconds": done - started}
        best = {key: min(best[key], value) for key, value in times.items()}
        decisions = args.runs * args.steps * len(POLICY_NAMES) * scenarios
        print(f"repeat {k + 1}/{args.repeat}: {args.runs} runs x {args.steps} steps x {len(POLICY_NAMES)} policies x "
              f"{scenarios} scenarios = {decisions:,} decisions: simulate {times['seconds']:.2f} s, "
              f"summarise {times['summary_seconds']:.2f} s ({decisions / times['seconds'] / 1e6:.1f} M decisions/s)")
        del env, rollouts, rows
    result = {
        "runs": args.runs, "steps": args.steps, "policies": len(POLICY_NAMES), "scenarios": scenarios,
        **{key: round(value, 3) for key, value in best.items()},
        "target_seconds": 3.0, "repeats": args.repeat, "processes": 1,
        "machine": f"{platform.machine()} {platform.processor() or platform.platform()}, {os.cpu_count()} cores",
        "python": platform.python_version(), "numpy": np.__version__,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
