"""benchmarks/cut_expressiveness.py on a tiny subset: one (n_r, n_t), three vocabulary sizes, few episodes."""

import csv

import numpy as np
import pytest

from benchmarks import cut_expressiveness as campaign


def test_tiny_campaign_writes_csv_figures_and_report(tmp_path):
    out = campaign.main(["--grid", "2x2", "--vocab", "0,1,4", "--episodes", "1024", "--seeds", "2",
                         "--validation-episodes", "16", "--no-baselines", "--out", str(tmp_path / "run"),
                         "--results", str(tmp_path / "results"),
                         "--algo", "learning_starts=1600", "batch_size=256"])
    with open(out / "cut_sweep.csv") as f:
        sweep = list(csv.DictReader(f))
    assert [(r["vocab_size"], r["expressiveness"], r["policy"]) for r in sweep] == [
        ("0", "0.0", "learned"), ("1", "0.25", "learned"), ("4", "1.0", "learned")]
    assert set(sweep[0]) >= {"n_robots", "n_targets", "vocab_size", "expressiveness", "policy", "rval_mean",
                             "rval_std", "episodes_to_95"}
    for row in sweep:
        # Per-agent episode reward of 25 steps of (negative) distances: finite, negative, not absurd.
        assert -200 < float(row["rval_mean"]) < 0 and float(row["rval_std"]) >= 0
        assert 0.512 <= float(row["episodes_to_95"]) <= 1.024  # mean over seeds of whole blocks
    with open(out / "cut_runs.csv") as f:
        runs = list(csv.DictReader(f))
    assert len(runs) == 3 * 2 and len({r["rval"] for r in runs}) > 1  # seeds and sizes differ
    for name in ("cut_fig1.png", "cut_fig2.png", "cut_fig3.png", "cut_fig4.png", "cut_report.md", "cut_sweep.csv"):
        assert (out / name).stat().st_size > 0 and (tmp_path / "results" / name).exists()
    report = (out / "cut_report.md").read_text()
    assert "-13.80 ± 0.02" in report  # the paper's Table 2 value beside ours
    assert "| 2 | 2 |" in report


def test_episodes_to_95_and_arguments():
    curve = np.asarray([-50.0, -30.0, -21.0, -20.0, -20.0])
    assert campaign.episodes_to_95(curve) == pytest.approx(3 * 0.512)  # -21 covers 96.7% of the way to -20
    assert campaign.episodes_to_95(np.asarray([-20.0, -25.0, -30.0])) == pytest.approx(0.512)  # no improvement
    assert campaign.vocab_sizes("all", 2, 3) == list(range(25))
    assert campaign.vocab_sizes("e:0,0.25,1", 3, 3) == [0, 2, 9]
    with pytest.raises(SystemExit, match="--grid item '3-3'"):
        campaign.parse_grid("3-3")
    with pytest.raises(SystemExit, match="--vocab"):
        campaign.vocab_sizes("a,b", 2, 2)
