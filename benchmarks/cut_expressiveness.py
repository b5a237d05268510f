"""The CUT paper's campaign (sections 4-5): language expressiveness vs learning, with NoComm and Opt.

    python -m benchmarks.cut_expressiveness                                  # the paper's campaign
    python -m benchmarks.cut_expressiveness --grid 2x2 --vocab 0,1,4 --episodes 2000 --seeds 2
    python -m benchmarks.cut_expressiveness --env delta=0.005 --algo actor_lr=2e-3 critic_input=global

For every ``(n_robots, n_targets)`` of ``--grid`` (default ``{2,3,4} x {2,3,4}``)
and every vocabulary size ``|W|`` of ``--vocab`` (default ``0 .. 4 n_r n_t``,
i.e. expressiveness ``e = |W| / (n_r n_t)`` in ``[0, 4]``), MADDPG
(``algos.maddpg``, Table 1 settings unless ``--algo`` overrides them) learns
the movement and communication policies for ``--episodes`` episodes of 25
steps; then the deterministic policies play ``--validation-episodes`` episodes.
The baselines learn only the movement policy, with the hand-made communication
of section 4.3: ``nocomm`` (always the empty symbol, ``|W| = 0``) and ``opt``
(one symbol per robot-target association, ``|W| = n_r n_t``).

One program per ``(n_r, n_t)``: the env is built with the largest vocabulary
of the sweep and every run masks the communication actions it does not have
(``MADDPGState.action_mask``, logits ``-inf``): a masked symbol is never sent,
so the movement agents' extra one-hot inputs stay 0 and get no gradient, and the
run learns the game with its own ``|W|``. (Not bit for bit: the Glorot scale of
the first layers depends on their padded fan-in.) All ``|W| x seeds`` runs of a
``(n_r, n_t)`` are ``vmap``-ped into one jitted training program, each baseline
into one more.

Measures, as the paper's:

* ``Rval``: the average overall reward of the agents on the validation
  episodes = the mean over validation episodes of ``(1 / N) sum_agents
  sum_t r_t`` (``N = 2 n_r`` agents; for the baselines the movement agents'
  mean, which is the same number: the communication rewards sum to the
  movement rewards since ``known_robot`` is a permutation). Every run is
  validated on the same episodes (same key).
* ``Rlearn``: the same average over the training episodes of each block of 512
  episodes. ``episodes_to_95``: thousands of episodes until ``Rlearn`` first
  covers 95% of its way from the first block to the final one (the mean of the
  last two blocks); rewards are negative, so "95% of the final value" is read
  as 95% of the improvement.

Outputs in ``--out`` (and copied to ``--results`` unless ``--no-copy``):
``cut_sweep.csv`` (one row per ``(n_r, n_t, |W|, policy)``, mean and std over
seeds), ``cut_runs.csv`` (per seed), ``cut_curves.csv`` (Rlearn per block), the
paper's Figures 1-4 redrawn (``cut_fig1..4.png``) and ``cut_report.md`` with our
Tables 2 and 3 beside the paper's.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import shutil
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import jaxmarl_sem
from algos.evaluate import evaluate
from algos.maddpg import MADDPGConfig, handmade_comm_policy, make_policy, make_trainer

GRID = [(r, t) for r in (2, 3, 4) for t in (2, 3, 4)]
BLOCK = 512  # episodes per Rlearn point (paper, section 5.3)
SELECTED_E = (0.25, 1.0, 3.0)  # Tables 2-3, Figure 3

# Paper, Table 2: Rval mean and std at e = 0.25, 1, 3.
PAPER_TABLE2 = {
    (2, 2): ((-37.84, 0.10), (-13.80, 0.02), (-13.03, 0.02)),
    (2, 3): ((-40.89, 0.12), (-15.48, 0.03), (-14.78, 0.03)),
    (2, 4): ((-28.80, 0.03), (-16.02, 0.02), (-15.47, 0.02)),
    (3, 2): ((-53.87, 0.17), (-24.92, 0.08), (-26.84, 0.04)),
    (3, 3): ((-36.75, 0.12), (-30.32, 0.05), (-32.48, 0.23)),
    (3, 4): ((-47.66, 0.10), (-41.72, 0.10), (-45.34, 0.15)),
    (4, 2): ((-51.85, 0.08), (-47.31, 0.12), (-53.56, 0.12)),
    (4, 3): ((-65.58, 0.08), (-63.20, 0.08), (-72.10, 0.20)),
    (4, 4): ((-74.47, 0.39), (-82.20, 0.20), (-88.40, 0.09)),
}
# Paper, Table 3: thousands of episodes to 95% of the final Rlearn: NoComm, Opt, e = 0.25, 1, 3.
PAPER_TABLE3 = {
    (2, 2): (2, 3, 2, 3, 4), (2, 3): (3, 3, 16, 6, 8), (2, 4): (3, 5, 13, 6, 8),
    (3, 2): (2, 3, 6, 6, 6), (3, 3): (3, 4, 12, 9, 9), (3, 4): (3, 8, 11, 13, 15),
    (4, 2): (3, 3, 5, 10, 9), (4, 3): (3, 10, 10, 9, 13), (4, 4): (3, 14, 12, 16, 3),
}


def parse_grid(text: str) -> list[tuple[int, int]]:
    if text == "all":
        return list(GRID)
    pairs = []
    for item in text.split(","):
        try:
            r, t = (int(x) for x in item.lower().split("x"))
        except ValueError:
            raise SystemExit(f"error: --grid item {item!r} is not of the form NRxNT (e.g. 3x2); or use 'all'") from None
        if r < 2 or t < 1:
            raise SystemExit(f"error: --grid item {item!r}: n_robots must be >= 2 and n_targets >= 1")
        pairs.append((r, t))
    return pairs


def vocab_sizes(text: str, n_r: int, n_t: int) -> list[int]:
    """``all``: 0 .. 4 n_r n_t; ``e:0,0.25,1`` expressiveness values (nearest |W|); else sizes ``0,1,4``."""
    if text == "all":
        return list(range(4 * n_r * n_t + 1))
    if text.startswith("e:"):
        return sorted({int(round(float(e) * n_r * n_t)) for e in text[2:].split(",")})
    try:
        sizes = sorted({int(v) for v in text.split(",")})
    except ValueError:
        raise SystemExit(f"error: --vocab {text!r}: give 'all', 'e:<e1>,<e2>..' or sizes like 0,1,4") from None
    if sizes[0] < 0:
        raise SystemExit(f"error: --vocab {text!r}: sizes must be >= 0")
    return sizes


def key_values(items: list[str], what: str) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"error: --{what} {item!r} is not key=value")
        k, v = item.split("=", 1)
        value = yaml.safe_load(v)  # 0.005 -> float, true -> bool, [64,64] -> list
        if isinstance(value, str):
            try:
                value = float(value)  # YAML reads 2e-3 as a string
            except ValueError:
                pass
        out[k] = tuple(value) if isinstance(value, list) else value
    return out


# --- training ------------------------------------------------------------------------------


def train_runs(env, cfg: MADDPGConfig, comm_vocab: list[int] | None, seeds: int, key, validation_episodes: int):
    """Train ``len(comm_vocab) x seeds`` runs (or ``seeds`` baseline runs) in one vmapped program.

    ``comm_vocab[i]``: the vocabulary size run block ``i`` may use (its comm actions ``0 .. |W|``).
    Returns ``(rval [runs], rlearn [runs, blocks])`` with runs ordered vocabulary-major.
    """
    episodes_per_update = cfg.num_envs * cfg.num_steps // env.episode_length
    updates_per_block = max(1, BLOCK // episodes_per_update)
    trainer = make_trainer(cfg, env, updates_per_block)
    runs = seeds * (len(comm_vocab) if comm_vocab else 1)
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(key, runs))
    if comm_vocab:
        allowed = np.repeat(np.asarray(comm_vocab), seeds)  # [runs]
        symbols = np.arange(env.vocab_size + 1)
        comm = (symbols[None, :] <= allowed[:, None]).astype(np.float32)  # [runs, V + 1]
        mask = dict(state.action_mask)
        mask["comm"] = jnp.broadcast_to(jnp.asarray(comm)[:, None, :], mask["comm"].shape)
        state = state.replace(action_mask=mask)
    chunk = jax.jit(jax.vmap(trainer.chunk))
    blocks = []
    for _ in range(trainer.num_updates // updates_per_block):
        state, metrics = chunk(state)
        # Per-agent mean episode reward, averaged over the block's episodes.
        blocks.append(np.nanmean(np.asarray(metrics["team_return"]), axis=1) / env.num_agents)
    policy = make_policy(cfg, env, masked=True)
    partner = handmade_comm_policy(env, cfg.handmade_comm) if cfg.handmade_comm else None
    validate = jax.jit(jax.vmap(lambda p: evaluate(env, policy, p, validation_episodes, jax.random.PRNGKey(7),
                                                   partner=partner)["return"]))
    rval = np.asarray(validate((state.params["actor"], state.action_mask)))
    return rval, np.stack(blocks, axis=1)


def episodes_to_95(curve: np.ndarray) -> float:
    """Thousands of episodes until ``curve`` (one point per BLOCK episodes) covers 95% of its improvement."""
    first, final = curve[0], np.mean(curve[-2:])
    if not final > first:
        return float(BLOCK / 1000)  # no improvement: "reached" at the first block
    reached = np.flatnonzero((curve - first) >= 0.95 * (final - first))
    return float((reached[0] + 1) * BLOCK / 1000)


def run_campaign(args) -> list[dict]:
    algo = dataclasses.replace(MADDPGConfig(), total_episodes=args.episodes, **key_values(args.algo, "algo"))
    env_kwargs = key_values(args.env, "env")
    key = jax.random.PRNGKey(args.seed)
    rows = []
    for n_r, n_t in parse_grid(args.grid):
        sizes = vocab_sizes(args.vocab, n_r, n_t)
        plan = [("learned", sizes, max(sizes))]
        if args.baselines:
            plan += [("nocomm", None, 0), ("opt", None, n_r * n_t)]
        for policy, sizes_, vocab in plan:
            env = jaxmarl_sem.make("cut", n_robots=n_r, n_targets=n_t, vocab_size=vocab, **env_kwargs)
            cfg = algo if policy == "learned" else dataclasses.replace(algo, handmade_comm=policy)
            key, k = jax.random.split(key)
            start = time.time()
            rval, rlearn = train_runs(env, cfg, sizes_, args.seeds, k, args.validation_episodes)
            wall = time.time() - start
            for i, size in enumerate(sizes_ or [vocab]):
                for s in range(args.seeds):
                    r = i * args.seeds + s
                    rows.append({"n_robots": n_r, "n_targets": n_t, "vocab_size": size,
                                 "expressiveness": size / (n_r * n_t), "policy": policy, "seed": s,
                                 "rval": float(rval[r]), "episodes_to_95": episodes_to_95(rlearn[r]),
                                 "rlearn": rlearn[r], "wall_s": wall})
            print(f"{n_r}x{n_t} {policy:7s} |W|={sizes_ or [vocab]} seeds={args.seeds}: "
                  f"Rval {np.round(rval.reshape(-1, args.seeds).mean(1), 2).tolist()} ({wall:.0f} s)", flush=True)
    return rows


# --- outputs --------------------------------------------------------------------------------


def aggregate(rows: list[dict]) -> list[dict]:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["n_robots"], r["n_targets"], r["vocab_size"], r["policy"]), []).append(r)
    out = []
    for (n_r, n_t, size, policy), rs in groups.items():
        rval = np.asarray([r["rval"] for r in rs])
        out.append({"n_robots": n_r, "n_targets": n_t, "vocab_size": size,
                    "expressiveness": round(size / (n_r * n_t), 4), "policy": policy,
                    "rval_mean": float(rval.mean()), "rval_std": float(rval.std()),
                    "episodes_to_95": float(np.mean([r["episodes_to_95"] for r in rs])), "seeds": len(rs)})
    return out


def write_csvs(out: Path, rows: list[dict], sweep: list[dict]) -> None:
    with open(out / "cut_sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, ["n_robots", "n_targets", "vocab_size", "expressiveness", "policy", "rval_mean",
                                    "rval_std", "episodes_to_95", "seeds"])
        writer.writeheader()
        writer.writerows(sweep)
    with open(out / "cut_runs.csv", "w", newline="") as f:
        fields = ["n_robots", "n_targets", "vocab_size", "expressiveness", "policy", "seed", "rval",
                  "episodes_to_95", "wall_s"]
        writer = csv.DictWriter(f, fields)
        writer.writeheader()
        writer.writerows([{k: r[k] for k in fields} for r in rows])
    with open(out / "cut_curves.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["n_robots", "n_targets", "vocab_size", "policy", "seed", "episodes", "rlearn"])
        for r in rows:
            for b, value in enumerate(r["rlearn"]):
                writer.writerow([r["n_robots"], r["n_targets"], r["vocab_size"], r["policy"], r["seed"],
                                 (b + 1) * BLOCK, f"{value:.4f}"])


def normalised_learned(sweep: list[dict]) -> dict[tuple, float]:
    """Rval of the learned policies z-scored over e within each (n_r, n_t) (Figures 1 and 3)."""
    out = {}
    for pair in {(s["n_robots"], s["n_targets"]) for s in sweep}:
        rs = [s for s in sweep if (s["n_robots"], s["n_targets"]) == pair and s["policy"] == "learned"]
        values = np.asarray([s["rval_mean"] for s in rs])
        std = values.std() if values.std() > 0 else 1.0
        for s, v in zip(rs, values):
            out[pair + (s["vocab_size"],)] = float((v - values.mean()) / std)
    return out


def nearest(sweep, pair, e, policy="learned"):
    rs = [s for s in sweep if (s["n_robots"], s["n_targets"]) == pair and s["policy"] == policy]
    return min(rs, key=lambda s: abs(s["expressiveness"] - e)) if rs else None


def plot_figures(out: Path, rows: list[dict], sweep: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    norm = normalised_learned(sweep)
    pairs = sorted({(s["n_robots"], s["n_targets"]) for s in sweep})

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=90)  # Figure 1
    by_e: dict[float, list[float]] = {}
    for (n_r, n_t, size), z in norm.items():
        by_e.setdefault(round(size / (n_r * n_t), 2), []).append(z)
    es = sorted(by_e)
    ax.plot(es, [np.mean(by_e[e]) for e in es], "o-")
    ax.set(xlabel="expressiveness e", ylabel="normalised Rval", title="Fig. 1: mean over (n_r, n_t)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "cut_fig1.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.8), dpi=90)  # Figure 2
    for i, pair in enumerate(pairs):
        rs = sorted((s for s in sweep if (s["n_robots"], s["n_targets"]) == pair and s["policy"] == "learned"),
                    key=lambda s: s["expressiveness"])
        line, = ax.plot([s["expressiveness"] for s in rs], [s["rval_mean"] for s in rs], ".-", label=f"{pair[0]}x{pair[1]}")
        opt = nearest(sweep, pair, 1.0, "opt")
        if opt:
            ax.plot([1.0], [opt["rval_mean"]], "*", color=line.get_color(), markersize=10)
    ax.set(xlabel="expressiveness e", ylabel="Rval", title="Fig. 2: learned (lines) and Opt (stars)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=3)
    fig.tight_layout()
    fig.savefig(out / "cut_fig2.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=90)  # Figure 3: spread over (n_r, n_t) and seeds
    data, labels = [], []
    for e in SELECTED_E:
        values = []
        for pair in pairs:
            best = nearest(sweep, pair, e)
            if best is None:
                continue
            rs = [r for r in rows if (r["n_robots"], r["n_targets"]) == pair and r["policy"] == "learned"]
            mean = np.mean([r["rval"] for r in rs])
            std = np.std([r["rval"] for r in rs]) or 1.0
            values += [(r["rval"] - mean) / std for r in rs if r["vocab_size"] == best["vocab_size"]]
        data.append(values)
        labels.append(f"e={e}")
    ax.boxplot(data)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.set(ylabel="normalised Rval", title="Fig. 3: per run, per (n_r, n_t)")
    fig.tight_layout()
    fig.savefig(out / "cut_fig3.png")
    plt.close(fig)

    shown = [p for p in ((2, 2), (3, 3), (4, 4)) if p in pairs] or pairs[:3]
    fig, axes = plt.subplots(1, len(shown), figsize=(4 * len(shown), 3), dpi=90, squeeze=False)  # Figure 4
    for ax, pair in zip(axes[0], shown):
        sizes = {nearest(sweep, pair, e)["vocab_size"] for e in SELECTED_E}
        for policy in ("learned", "nocomm", "opt"):
            for size in sorted(sizes) if policy == "learned" else [None]:
                rs = [r for r in rows if (r["n_robots"], r["n_targets"]) == pair and r["policy"] == policy
                      and (size is None or r["vocab_size"] == size)]
                if not rs:
                    continue
                curve = np.mean([r["rlearn"] for r in rs], axis=0)
                label = f"e={size / (pair[0] * pair[1]):.2f}" if size is not None else policy
                ax.plot((np.arange(len(curve)) + 1) * BLOCK / 1000, curve, label=label)
        ax.set(title=f"Fig. 4: {pair[0]}x{pair[1]}", xlabel="episodes (1e3)", ylabel="Rlearn")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "cut_fig4.png")
    plt.close(fig)


def write_report(out: Path, args, sweep: list[dict], wall: float) -> None:
    pairs = sorted({(s["n_robots"], s["n_targets"]) for s in sweep})
    lines = ["# CUT expressiveness campaign", "",
             f"Command: `python -m benchmarks.cut_expressiveness {' '.join(args.argv)}`  ",
             f"Machine: {jax.devices()[0].device_kind} ({jax.default_backend()}), jax {jax.__version__}; "
             f"wall time {wall / 60:.1f} min; {args.episodes} learning episodes, {args.seeds} seeds, "
             f"{args.validation_episodes} validation episodes.  ",
             f"Env overrides: {args.env or 'none (paper)'}; algo overrides: {args.algo or 'none (Table 1)'}.", "",
             "Rval = mean over the validation episodes of the per-agent episode reward (1/N sum over agents and "
             "steps); episodes_to_95 = thousands of episodes until Rlearn (per 512-episode block) covers 95% of its "
             "improvement from the first block to the final one.", "",
             "## Table 2: Rval (ours mean ± std over seeds | paper)", "",
             "| n_r | n_t | e=0.25 ours | paper | e=1 ours | paper | e=3 ours | paper | Opt ours | NoComm ours |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for pair in pairs:
        cells = []
        for i, e in enumerate(SELECTED_E):
            s = nearest(sweep, pair, e)
            ours = f"{s['rval_mean']:.2f} ± {s['rval_std']:.2f} (e={s['expressiveness']:.2f})" if s else "-"
            paper = PAPER_TABLE2.get(pair)
            cells += [ours, f"{paper[i][0]:.2f} ± {paper[i][1]:.2f}" if paper else "-"]
        for policy in ("opt", "nocomm"):
            s = nearest(sweep, pair, 0.0, policy)
            cells.append(f"{s['rval_mean']:.2f} ± {s['rval_std']:.2f}" if s else "-")
        lines.append(f"| {pair[0]} | {pair[1]} | " + " | ".join(cells) + " |")
    lines += ["", "## Table 3: thousands of episodes to 95% of the final Rlearn (ours | paper)", "",
              "| n_r | n_t | NoComm | Opt | e=0.25 | e=1 | e=3 |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for pair in pairs:
        paper = PAPER_TABLE3.get(pair, ("-",) * 5)
        cells = []
        for i, (policy, e) in enumerate((("nocomm", 0.0), ("opt", 1.0), ("learned", 0.25), ("learned", 1.0),
                                         ("learned", 3.0))):
            s = nearest(sweep, pair, e, policy)
            cells.append(f"{s['episodes_to_95']:.1f} \\| {paper[i]}" if s else f"- \\| {paper[i]}")
        lines.append(f"| {pair[0]} | {pair[1]} | " + " | ".join(cells) + " |")
    best = []
    for pair in pairs:
        rs = [s for s in sweep if (s["n_robots"], s["n_targets"]) == pair and s["policy"] == "learned"]
        top = max(rs, key=lambda s: s["rval_mean"])
        best.append(f"{pair[0]}x{pair[1]}: e={top['expressiveness']:.2f}")
    lines += ["", "## Observations", "", "Best learned e per (n_r, n_t): " + "; ".join(best) + ".", "",
              "Where and why ours can differ from the paper: (1) the paper's game is undamped and the movement "
              "observation has no velocity, so a memoryless movement policy cannot brake; with delta = 0.02 the "
              "best one is barely better than standing still, which flattens every curve (`--env delta=0.005` "
              "makes knowing the target pay; `--env damping=... observe_velocity=true` are our extensions). "
              "(2) With the Table 1 learning rate 1e-2 the hidden ReLUs of the communication actors (two distinct "
              "inputs each) die early and no symbol is learned (`--algo actor_lr=2e-3 critic_input=global` learns "
              "one); the paper does not report its critic input or target-update settings. (3) Rval's scale depends "
              "on the reward normalisation, which the paper leaves implicit; we report the per-agent mean. "
              "(4) Padding the vocabulary to the sweep's largest |W| changes the Glorot scale of the first layers.",
              "", "![Fig. 1](cut_fig1.png) ![Fig. 2](cut_fig2.png)", "", "![Fig. 3](cut_fig3.png)", "",
              "![Fig. 4](cut_fig4.png)"]
    (out / "cut_report.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> Path:
    import sys

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grid", default="all", help="'all' or NRxNT,... e.g. 2x2,3x3")
    parser.add_argument("--vocab", default="all", help="'all' (0..4 n_r n_t), 'e:0,0.25,1,3' or sizes 0,1,4")
    parser.add_argument("--episodes", type=int, default=20_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--validation-episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-baselines", dest="baselines", action="store_false")
    parser.add_argument("--env", nargs="*", default=[], help="CUT kwargs, e.g. delta=0.005")
    parser.add_argument("--algo", nargs="*", default=[], help="MADDPGConfig fields, e.g. actor_lr=2e-3")
    parser.add_argument("--out", default=None, help="run folder (default runs/cut_<time>)")
    parser.add_argument("--results", default=str(Path(__file__).parent / "results"))
    parser.add_argument("--no-copy", dest="copy", action="store_false")
    args = parser.parse_args(argv)
    args.argv = argv
    if args.seeds < 1 or args.episodes < BLOCK:
        raise SystemExit(f"error: --seeds must be >= 1 and --episodes >= {BLOCK} (one Rlearn block)")
    out = Path(args.out or f"runs/cut_{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    rows = run_campaign(args)
    wall = time.time() - start
    sweep = aggregate(rows)
    write_csvs(out, rows, sweep)
    plot_figures(out, rows, sweep)
    write_report(out, args, sweep, wall)
    if args.copy:
        results = Path(args.results)
        results.mkdir(parents=True, exist_ok=True)
        for name in ("cut_sweep.csv", "cut_runs.csv", "cut_fig1.png", "cut_fig2.png", "cut_fig3.png",
                     "cut_fig4.png", "cut_report.md"):
            shutil.copy2(out / name, results / name)
    print(f"wrote {out} in {wall:.0f} s")
    return out


if __name__ == "__main__":
    main()
