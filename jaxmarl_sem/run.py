"""The host loop: jitted training chunks with logging, checkpoints and resume in between.

An algorithm provides a :class:`Trainer`: ``init(key) -> state`` and
``chunk(state) -> (state, metrics)``, where ``chunk`` runs
``logging.updates_per_chunk`` updates inside one jitted ``lax.scan`` and
``metrics`` holds one value per update. The host loop

* vmaps both over ``num_seeds`` seeds (one program, ``num_seeds`` results),
* shards the environment batch over all local devices (see ``distributed.py``),
* after every chunk appends the metrics to ``metrics.csv`` and TensorBoard,
  updates the progress bar (env-steps/s, return, success) and saves an orbax
  checkpoint of the whole training state (atomic: written aside, then renamed),
* on ``resume=true`` restores the last checkpoint, drops metric rows written
  after it, and continues; the result equals an uninterrupted run because the
  training state carries its random key,
* at the end draws ``curve.png``.

Run folder: ``config.yaml``, ``metrics.csv``, ``tb/``, ``checkpoints/``,
``curve.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from jaxmarl_sem.config import RunConfig
from jaxmarl_sem import distributed


@dataclasses.dataclass
class Trainer:
    init: Callable[[jax.Array], Any]
    chunk: Callable[[Any], tuple[Any, dict]]
    num_updates: int
    env_steps_per_update: int
    batch_axes: Callable[[Any], Any] | None = None  # state -> pytree of bools: leaf's axis 0 is the env batch
    final_metric: str = "return"  # shown in the progress bar and plotted


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def resolve_run_dir(cfg: RunConfig) -> Path:
    root = Path(cfg.logging.runs_root)
    if cfg.run_dir:
        return Path(cfg.run_dir)
    prefix = f"{cfg.algo_name}_{cfg.env_name}_"
    if cfg.resume:
        previous = sorted(p for p in root.glob(prefix + "*") if (p / "checkpoints").exists())
        if not previous:
            raise FileNotFoundError(f"resume=true but no earlier run {prefix}* with checkpoints under {root}/")
        return previous[-1]
    base = root / (prefix + time.strftime("%Y%m%d-%H%M%S"))
    candidate, n = base, 1
    while candidate.exists():
        candidate, n = Path(f"{base}-{n}"), n + 1
    return candidate


class MetricsLog:
    """``metrics.csv`` (one row per update and seed) plus TensorBoard scalars."""

    def __init__(self, path: Path, tensorboard_dir: Path | None, keep_until_update: int | None):
        self.path = path
        self.fields: list[str] | None = None
        if keep_until_update is not None and path.exists():
            self._truncate(keep_until_update)
        elif path.exists():
            path.unlink()
        if path.exists():
            with open(path) as f:
                self.fields = next(csv.reader(f), None)
        self.tb = None
        if tensorboard_dir is not None:
            from tensorboardX import SummaryWriter

            purge = None if keep_until_update is None else keep_until_update + 1
            self.tb = SummaryWriter(str(tensorboard_dir), purge_step=purge)

    def _truncate(self, keep_until_update: int) -> None:
        with open(self.path) as f:
            rows = list(csv.DictReader(f))
            fields = rows[0].keys() if rows else []
        kept = [r for r in rows if int(r["update"]) <= keep_until_update]
        lines = [",".join(fields)] + [",".join(r[k] for k in fields) for r in kept]
        _atomic_write(self.path, "\n".join(lines) + "\n" if kept else "")
        if not kept:
            self.path.unlink()

    def write(self, first_update: int, env_steps_per_update: int, metrics: dict[str, np.ndarray]) -> None:
        """``metrics[name]`` has shape ``[num_seeds, updates_in_chunk]``."""
        names = sorted(metrics)
        num_seeds, num_updates = next(iter(metrics.values())).shape
        if self.fields is None:
            self.fields = ["update", "env_steps", "seed"] + names
            with open(self.path, "w") as f:
                f.write(",".join(self.fields) + "\n")
        with open(self.path, "a") as f:
            for u in range(num_updates):
                update = first_update + u
                for s in range(num_seeds):
                    values = [update, update * env_steps_per_update, s] + [float(metrics[n][s, u]) for n in names]
                    f.write(",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in values) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if self.tb is not None:
            for u in range(num_updates):
                step = (first_update + u) * env_steps_per_update
                for n in names:
                    self.tb.add_scalar(n, float(np.mean(metrics[n][:, u])), step)
            self.tb.flush()

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


class Checkpoints:
    def __init__(self, directory: Path, keep: int):
        import orbax.checkpoint as ocp

        self.ocp = ocp
        self.manager = ocp.CheckpointManager(
            directory.resolve(), options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
        )

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, update: int, state: Any, meta: dict) -> None:
        ocp = self.ocp
        self.manager.save(
            update, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta))
        )
        # Wait so that a kill right after this call cannot lose the checkpoint.
        self.manager.wait_until_finished()

    def restore(self, update: int, like: Any) -> tuple[Any, dict]:
        ocp = self.ocp
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        restored = self.manager.restore(
            update, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore())
        )
        return restored["state"], restored["meta"]

    def close(self) -> None:
        self.manager.close()


def load_checkpoint(run_dir: str | Path, like: Any, update: int | None = None) -> tuple[Any, dict]:
    """The training state saved in ``run_dir`` (the latest one unless ``update`` is given)."""
    checkpoints = Checkpoints(Path(run_dir) / "checkpoints", keep=1_000_000)
    try:
        update = checkpoints.latest() if update is None else update
        if update is None:
            raise FileNotFoundError(f"no checkpoint in {run_dir}/checkpoints")
        return checkpoints.restore(update, like)
    finally:
        checkpoints.close()


def load_run(run_dir: str | Path):
    """``(module, cfg, env, state)`` of a run folder: its algorithm module, validated config, a fresh
    env and the training state of the latest checkpoint (every seed, leading seed axis).

    The module recorded in ``meta.yaml`` (e.g. ``algos.mappo``) is imported by name, as the env
    registry imports envs: it provides ``SCHEMA``, ``build``, ``make_policy`` and ``policy_params``.
    """
    import importlib

    from jaxmarl_sem.config import load_saved_config
    from jaxmarl_sem.registry import make

    run_dir = Path(run_dir)
    meta = yaml.safe_load((run_dir / "meta.yaml").read_text())
    module = importlib.import_module(meta["module"])
    cfg = load_saved_config(yaml.safe_load((run_dir / "config.yaml").read_text()), meta["entry_point"], module.SCHEMA)
    cfg = dataclasses.replace(cfg, module=meta["module"])
    env = make(cfg.env_name, **cfg.env_kwargs)
    trainer = module.build(cfg)
    seeds = jax.random.split(jax.random.PRNGKey(cfg.seed), cfg.num_seeds)
    like = jax.eval_shape(jax.vmap(trainer.init), seeds)
    state, _ = load_checkpoint(run_dir, like)
    return module, cfg, env, state


def _check_resumable(run_dir: Path, cfg: RunConfig) -> None:
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    current = dict(cfg.raw)
    for key in ("resume", "run_dir"):
        saved.pop(key, None)
        current.pop(key, None)
    if saved != current:
        diff = sorted(k for k in set(saved) | set(current) if saved.get(k) != current.get(k))
        raise ValueError(f"cannot resume {run_dir}: its config differs in {diff}; resume with the same overrides")


def train(cfg: RunConfig, trainer: Trainer, on_chunk: Callable | None = None):
    """Run (or resume) ``trainer`` under ``cfg``; returns ``(final_state, run_dir)``."""
    run_dir = resolve_run_dir(cfg)
    resuming = cfg.resume and (run_dir / "checkpoints").exists()
    if cfg.resume and not resuming and cfg.run_dir:
        raise FileNotFoundError(f"resume=true but {run_dir} has no checkpoints")
    run_dir.mkdir(parents=True, exist_ok=True)
    if resuming:
        _check_resumable(run_dir, cfg)
    else:
        _atomic_write(run_dir / "config.yaml", yaml.safe_dump(cfg.raw, sort_keys=False))
        meta = {
            "entry_point": cfg.algo_name,
            "module": cfg.module,
            "env": cfg.env_name,
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "jax": jax.__version__,
            "devices": [d.device_kind for d in jax.local_devices()],
        }
        _atomic_write(run_dir / "meta.yaml", yaml.safe_dump(meta, sort_keys=False))

    mesh = distributed.batch_mesh(global_devices=jax.process_count() > 1)
    seeds = jax.random.split(jax.random.PRNGKey(cfg.seed), cfg.num_seeds)
    init = jax.jit(jax.vmap(trainer.init))
    state = init(seeds)
    state = distributed.place(state, mesh, trainer.batch_axes, seed_axis=True)
    shardings = jax.tree.map(lambda x: x.sharding, state)
    chunk = jax.jit(jax.vmap(trainer.chunk), out_shardings=(shardings, None), donate_argnums=0)

    per_chunk = cfg.logging.updates_per_chunk
    if trainer.num_updates % per_chunk:
        raise ValueError(f"the trainer's {trainer.num_updates} updates are not a multiple of {per_chunk} per chunk")
    num_chunks = trainer.num_updates // per_chunk
    checkpoints = Checkpoints(run_dir / "checkpoints", cfg.logging.keep_checkpoints) if cfg.logging.checkpoint else None
    done_updates = 0
    if resuming and checkpoints is not None and checkpoints.latest() is not None:
        restored, meta = checkpoints.restore(checkpoints.latest(), state)
        state = jax.tree.map(lambda x, s: jax.device_put(x, s), restored, shardings)
        done_updates = int(meta["updates"])
    log = MetricsLog(
        run_dir / "metrics.csv",
        run_dir / "tb" if cfg.logging.tensorboard else None,
        keep_until_update=done_updates if resuming else None,
    )
    bar = None
    if cfg.logging.progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=trainer.num_updates * trainer.env_steps_per_update * cfg.num_seeds,
            initial=done_updates * trainer.env_steps_per_update * cfg.num_seeds,
            unit="step",
            unit_scale=True,
            desc=f"{cfg.algo_name} {cfg.env_name}",
        )
    try:
        for c in range(done_updates // per_chunk, num_chunks):
            t0 = time.perf_counter()
            state, metrics = chunk(state)
            metrics = jax.device_get(metrics)
            elapsed = time.perf_counter() - t0
            n = next(iter(metrics.values())).shape[1]
            first = done_updates + 1
            done_updates += n
            log.write(first, trainer.env_steps_per_update, metrics)
            if checkpoints is not None:
                checkpoints.save(done_updates, state, {"updates": done_updates, "env_steps": done_updates * trainer.env_steps_per_update})
            if on_chunk is not None:
                on_chunk(state, metrics, done_updates)
            if bar is not None:
                steps = n * trainer.env_steps_per_update * cfg.num_seeds
                postfix = {"steps/s": f"{steps / elapsed:,.0f}"}
                for key in (trainer.final_metric, "success"):
                    if key in metrics:
                        postfix[key] = f"{np.nanmean(metrics[key][:, -1]):.3g}"
                bar.set_postfix(postfix)
                bar.update(steps)
    finally:
        if bar is not None:
            bar.close()
        log.close()
        if checkpoints is not None:
            checkpoints.close()
    if cfg.logging.plot:
        from jaxmarl_sem.plot import plot_runs

        plot_runs([run_dir], run_dir / "curve.png", metric=trainer.final_metric)
    return state, run_dir
