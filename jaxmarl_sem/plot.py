"""Learning curves: ``python -m jaxmarl_sem.plot RUN_DIR [RUN_DIR ...] [--metric return] [--out curves.png]``.

Reads each run's ``metrics.csv`` and draws the metric against environment
steps, the mean over seeds as a line and the min-max over seeds as a band.
"""

from __future__ import annotations

import argparse
import csv
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np


def read_metric(run_dir: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``(env_steps [U], values [seeds, U])`` from ``run_dir/metrics.csv`` (NaN where absent)."""
    by_seed: dict[int, dict[int, float]] = defaultdict(dict)
    with open(Path(run_dir) / "metrics.csv") as f:
        reader = csv.DictReader(f)
        if metric not in (reader.fieldnames or []):
            raise KeyError(f"{run_dir}/metrics.csv has no column {metric!r}; columns: {reader.fieldnames}")
        for row in reader:
            by_seed[int(row["seed"])][int(float(row["env_steps"]))] = float(row[metric])
    steps = np.array(sorted({s for values in by_seed.values() for s in values}))
    values = np.array([[by_seed[seed].get(s, np.nan) for s in steps] for seed in sorted(by_seed)])
    return steps, values


def plot_runs(run_dirs, out: Path, metric: str = "return", labels=None, smooth: int = 1) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
    for i, run_dir in enumerate(run_dirs):
        steps, values = read_metric(Path(run_dir), metric)
        if smooth > 1:
            kernel = np.ones(smooth) / smooth
            values = np.array([np.convolve(np.nan_to_num(v), kernel, mode="same") for v in values])
        label = labels[i] if labels else Path(run_dir).name
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (no episode finished yet)
            ax.plot(steps, np.nanmean(values, 0), label=label)
            if values.shape[0] > 1:
                ax.fill_between(steps, np.nanmin(values, 0), np.nanmax(values, 0), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description="Overlay the learning curves of several runs.")
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--metric", default="return")
    parser.add_argument("--out", default="curves.png")
    parser.add_argument("--smooth", type=int, default=1, help="moving-average window in updates")
    args = parser.parse_args(argv)
    print(plot_runs(args.run_dirs, Path(args.out), args.metric, smooth=args.smooth))


if __name__ == "__main__":
    main()
