#!/usr/bin/env python3
"""Learning curves of a time_to_solve.sh run (CURVES=FILE): every run's greedy
evaluations against env steps and against training seconds, one line a run,
coloured by peer, with the env's threshold.

  plot_curves.py RUNS.jsonl OUT.png [--title TEXT] [--threshold R]

Needs matplotlib (the SB3 venv has it).
"""

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {"ours": "tab:blue", "sb3-dqn-rlzoo": "tab:orange"}
LABELS = {"ours": "ours (Python actors, Rust learner)", "sb3-dqn-rlzoo": "SB3 DQN, rl-zoo"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs")
    ap.add_argument("out")
    ap.add_argument("--title", default="")
    ap.add_argument("--threshold", type=float)
    args = ap.parse_args()
    rows = [json.loads(line) for line in open(args.runs) if line.strip()]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    seen = set()
    for r in rows:
        curve = r.get("curve") or []
        if not curve:
            continue
        steps = [c[0] for c in curve]
        secs = [c[1] for c in curve]
        means = [c[2] for c in curve]
        peer = r["peer"]
        label = None if peer in seen else LABELS.get(peer, peer)
        seen.add(peer)
        colour = COLOURS.get(peer, "tab:gray")
        axes[0].plot(steps, means, color=colour, alpha=0.7, lw=1, label=label)
        axes[1].plot(secs, means, color=colour, alpha=0.7, lw=1, label=label)
    for ax, x in zip(axes, ["env steps", "training seconds"]):
        if args.threshold is not None:
            ax.axhline(args.threshold, color="black", ls="--", lw=0.8)
        ax.set_xlabel(x)
        ax.set_ylabel("greedy mean return (20 episodes)")
        ax.grid(alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].legend(loc="lower right")
    fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
