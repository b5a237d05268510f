"""The host loop: run folder, resume after a kill, evaluation and plotting CLIs, sharding over devices."""

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
# 300 tiny updates in chunks of 10: long enough to be killed in the middle.
RUN = [
    "env=lbf", "algo.num_envs=8", "algo.num_steps=4", "algo.total_env_steps=9600", "algo.lr=0.001",
    "logging.updates_per_chunk=10", "logging.progress=false", "num_seeds=2",
]


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def rows(run_dir):
    with open(Path(run_dir) / "metrics.csv") as f:
        return list(csv.reader(f))


def checkpoint_steps(run_dir):
    directory = Path(run_dir) / "checkpoints"
    return sorted(int(p.name) for p in directory.iterdir() if p.name.isdigit()) if directory.exists() else []


def test_resume_after_kill_matches_an_uninterrupted_run(tmp_path):
    full, killed = tmp_path / "full", tmp_path / "killed"
    result = cli("algos.ippo", *RUN, f"run_dir={full}")
    assert result.returncode == 0, result.stderr
    for name in ("config.yaml", "meta.yaml", "metrics.csv", "curve.png"):
        assert (full / name).exists(), name
    assert len(rows(full)) == 1 + 300 * 2  # header + updates x seeds

    process = subprocess.Popen(
        [sys.executable, "-m", "algos.ippo", *RUN, f"run_dir={killed}"], cwd=ROOT,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(checkpoint_steps(killed)) < 2 and process.poll() is None:
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    saved = checkpoint_steps(killed)
    assert saved and saved[-1] < 300

    result = cli("algos.ippo", *RUN, f"run_dir={killed}", "resume=true")
    assert result.returncode == 0, result.stderr
    assert rows(killed) == rows(full), "resumed run must log exactly what the uninterrupted run logged"


def test_resume_refuses_a_different_config(tmp_path):
    run_dir = tmp_path / "run"
    short = [a for a in RUN if not a.startswith("algo.total_env_steps")] + ["algo.total_env_steps=640"]
    assert cli("algos.ippo", *short, f"run_dir={run_dir}").returncode == 0
    result = cli("algos.ippo", *short, "algo.lr=0.01", f"run_dir={run_dir}", "resume=true")
    assert result.returncode != 0 and "differs" in result.stderr


def test_evaluate_and_plot_clis(tmp_path):
    run_dir = tmp_path / "run"
    short = [a for a in RUN if not a.startswith("algo.total_env_steps")] + ["algo.total_env_steps=640"]
    assert cli("algos.mappo", *short, f"run_dir={run_dir}").returncode == 0
    result = cli("algos.evaluate", str(run_dir), "--episodes", "32")
    assert result.returncode == 0, result.stderr
    assert '"mean_over_seeds"' in result.stdout and '"success"' in result.stdout
    out = tmp_path / "both.png"
    result = cli("jaxmarl_sem.plot", str(run_dir), str(run_dir), "--out", str(out))
    assert result.returncode == 0 and out.stat().st_size > 1000


def test_training_shards_the_env_batch_over_two_devices(tmp_path):
    script = textwrap.dedent(
        f"""
        import jax, jaxmarl_sem
        from jaxmarl_sem import distributed
        from algos.mappo import PPOConfig, make_trainer
        assert jax.local_device_count() == 2
        env = jaxmarl_sem.make("lbf")
        cfg = PPOConfig(critic="local", num_envs=64, num_steps=16, total_env_steps=64 * 16 * 60, lr=1e-3)
        trainer = make_trainer(cfg, env, updates_per_chunk=60)
        mesh = distributed.batch_mesh()
        state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 1))
        state = distributed.place(state, mesh, trainer.batch_axes)
        shards = {{len(x.sharding.device_set) for x in jax.tree.leaves(state.env_state)}}
        assert shards == {{2}}, shards
        assert len(state.params["actor"]["params"]["Torso_0"]["MLP_0"]["Dense_0"]["kernel"].sharding.device_set) == 2
        state, metrics = jax.jit(jax.vmap(trainer.chunk))(state)
        success = metrics["success"][0]
        print("early", float(success[:5].mean()), "late", float(success[-5:].mean()))
        assert float(success[-5:].mean()) > 0.8 > float(success[:5].mean())
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
