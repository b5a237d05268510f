"""Scaling over the GPUs of one host: training env-steps/s on 1, 2, 4, 8 devices at fixed envs per device.

    python -m benchmarks.scale                         # MAPPO ssl_3v3 and IPPO lbf, every device count available
    python -m benchmarks.scale --runs ippo:lbf --devices 1 2 --envs-per-device 4096
    python -m benchmarks.scale --cpu-devices 2         # CPU check with 2 emulated devices

Each device count runs in its own process that sees only that many devices
(``CUDA_VISIBLE_DEVICES`` on GPUs, ``--xla_force_host_platform_device_count``
on the CPU), so the training code is exactly what users run: the env batch is
sharded over all visible devices and gradients are averaged by XLA. It prints
env-steps/s and the scaling efficiency ``sps(N) / (N * sps(1))``, and with
``--curves`` the mean return of the last updates, to compare learning with the
one-device run of the same total batch. NCCL's NVLink multicast stays off
(``NCCL_NVLS_ENABLE=0``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

WORKER = """
import json, sys, time, jax, numpy as np
import jaxmarl_sem
from jaxmarl_sem import distributed
import importlib
algo, env_name, num_envs, updates, extra = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5:]
module = importlib.import_module(f"algos.{algo}")
from jaxmarl_sem.config import load_config
cfg = load_config(module.CONFIG_DIR, algo, [f"env={env_name}", f"algo.num_envs={num_envs}", *extra], module.SCHEMA)
import dataclasses
trainer = module.build(dataclasses.replace(cfg, logging=dataclasses.replace(cfg.logging, updates_per_chunk=updates)))
mesh = distributed.batch_mesh()
state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(0), 1))
state = distributed.place(state, mesh, trainer.batch_axes)
chunk = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0)
state, metrics = jax.block_until_ready(chunk(state))
t0 = time.perf_counter()
state, metrics = jax.block_until_ready(chunk(state))
elapsed = time.perf_counter() - t0
ret = np.asarray(metrics[trainer.final_metric])
print(json.dumps({"devices": jax.device_count(), "device": jax.devices()[0].device_kind, "num_envs": num_envs,
                  "steps_per_s": updates * trainer.env_steps_per_update / elapsed,
                  "final_metric": float(np.nanmean(ret[:, -max(1, updates // 4):]))}))
"""


def run_one(algo, env_name, devices, envs_per_device, updates, extra, cpu):
    env = dict(os.environ, NCCL_NVLS_ENABLE="0")
    if cpu:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
        env["JAX_PLATFORMS"] = "cpu"
    else:
        env["CUDA_VISIBLE_DEVICES"] = ",".join(str(i) for i in range(devices))
    cmd = [sys.executable, "-c", WORKER, algo, env_name, str(devices * envs_per_device), str(updates), *extra]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{algo} {env_name} on {devices} devices failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def available_gpus() -> int:
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True)
        return len([line for line in out.stdout.splitlines() if line.startswith("GPU")])
    except FileNotFoundError:
        return 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", nargs="+", default=["mappo:ssl_3v3", "ippo:lbf"], help="algo:env pairs")
    parser.add_argument("--devices", type=int, nargs="+", default=None, help="device counts (default 1 2 4 8 <= available)")
    parser.add_argument("--envs-per-device", type=int, default=4096)
    parser.add_argument("--updates", type=int, default=5, help="updates per timed chunk")
    parser.add_argument("--cpu-devices", type=int, default=0, help="emulate this many CPU devices instead of GPUs")
    parser.add_argument("--set", nargs="*", default=[], help="extra Hydra overrides for every run")
    parser.add_argument("--json", help="append results as JSON lines")
    args = parser.parse_args(argv)

    cpu = args.cpu_devices > 0
    available = args.cpu_devices if cpu else available_gpus()
    if available < 1:
        parser.error("no GPU found; use --cpu-devices N to emulate devices on the CPU")
    counts = args.devices or [n for n in (1, 2, 4, 8) if n <= available]
    for run in args.runs:
        algo, env_name = run.split(":")
        rows = [run_one(algo, env_name, n, args.envs_per_device, args.updates, args.set, cpu) for n in counts]
        base = rows[0]["steps_per_s"] / counts[0]
        print(f"# {algo} {env_name}, {args.envs_per_device} envs per device, {rows[0]['device']}")
        print(f"{'devices':>8} {'envs':>8} {'env-steps/s':>14} {'efficiency':>11} {'final ' + 'metric':>13}")
        for n, row in zip(counts, rows):
            row["efficiency"] = row["steps_per_s"] / (n * base)
            print(f"{n:>8} {row['num_envs']:>8} {row['steps_per_s']:>14,.0f} {row['efficiency']:>11.2f} "
                  f"{row['final_metric']:>13.3g}")
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps({**row, "algo": algo, "env": env_name, "date": time.strftime("%Y-%m-%d")}) + "\n")


if __name__ == "__main__":
    main()
