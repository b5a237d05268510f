"""SemDiv: LLM-generated, semantically diverse teammates and a multi-head agent that adapts to them.

    python -m llm.semdiv env=lbf                                   # offline stand-in backend, small budgets
    python -m llm.semdiv env=lbf llm.backend=litellm llm.model=gpt-4o semdiv.teammate_env_steps=1000000

Iteration ``n`` (paper section 3, Appendix B):

1. the behaviour generator proposes a new coordination behaviour in natural
   language from the task, the previous behaviours and similarity feedback;
2. the reward generator writes its reward function; every reply goes through
   the sandboxed reward compiler, and rejections are fed back (``reward_retries``);
3. ``candidates`` teammates (one per proposal of this round) train in one
   vmapped VDN program on the task reward plus their generated reward, whose
   weight decays from 1 to 0;
4. verification: the reward compiled and was not constant during training;
   the task is completed (self-play success >= ``success_threshold``); an LLM
   judge confirms the behaviour from episode summaries; and the teammate is
   novel: the current agent's best head earns less than ``(1 - novelty_epsilon)``
   times the teammate's self-play return with it (Eq. 2). A behaviour gets
   ``max_attempts`` attempts; invalid ones are recorded with the reason;
5. a valid teammate gets a new head of the agent, trained with the old heads
   frozen and an L2 penalty (``extractor_l2``) towards the previous feature
   extractor (Eq. 4), against the teammate's checkpoints.

After each iteration the pipeline state (behaviours, reward sources,
verification results, teammate and agent parameters) is checkpointed in the
run folder; ``resume=true`` continues after the last saved iteration. At the
end the agent meets the held-out test teammates (:mod:`llm.behaviours`): an
LLM picks a head from each teammate's description (and, as the ablation, the
most similar description by TF-IDF cosine), and R1 (task success) and R2 (the
teammate's preferred behaviour happened) are reported in ``report.md``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import jaxmarl_sem
from algos import vdn
from algos.evaluate import episode
from llm.behaviours import TEST_TEAMMATES, Behaviour
from llm.client import LLMClient
from llm.config import LLMConfig
from llm.errors import BudgetExceeded, LLMError, RewardRejected
from llm.prompts import (alignment_prompt, behaviour_prompt, head_prompt, parse_behaviour, parse_head,
                         parse_verdict, reward_prompt)
from llm.reward_compiler import compile_reward, reward_api_text
from llm.selection import similarity_head
from llm.teammates import (collect_jitted, generated_reward_spread, pair_metrics, policy_of, teammate_partner,
                           train_agent_head, train_teammates)

CONFIG_DIR = Path(__file__).parent / "conf"


@dataclasses.dataclass(frozen=True)
class SemDivConfig:
    num_teammates: int = 2  # valid teammates (= agent heads) to generate; the paper uses 6
    max_rounds: int = 6  # proposal rounds at most
    candidates: int = 1  # proposals per round, trained in one vmapped program
    max_attempts: int = 2  # per behaviour (paper: 2)
    reward_retries: int = 2  # rewrites of a rejected reward per attempt
    teammate_env_steps: int = 200_000  # paper (Table 2): 1e6 LBF, 5e6 PP
    agent_env_steps: int = 100_000  # per head; paper: 3e5 LBF, 5e5 PP
    teammate_checkpoints: int = 4  # the agent meets the teammate at this many stages of its training
    success_threshold: float = 0.3  # paper: 0.3 LBF/PP, 0.5 SMACv2/GRF
    novelty_epsilon: float = 0.2
    extractor_l2: float = 500.0
    eval_episodes: int = 256
    alignment_episodes: int = 5
    num_test_teammates: int = 5
    test_teammate_env_steps: int = 200_000


@dataclasses.dataclass
class Record:
    """One proposed behaviour and what became of it."""

    round: int
    behaviour: str
    reward_source: str = ""
    valid: bool = False
    reason: str = ""
    attempts: int = 0
    self_play: dict = dataclasses.field(default_factory=dict)
    cross_play: float | None = None
    head: int | None = None


def _vdn_config(base: dict, **changes) -> vdn.VDNConfig:
    base = {k: tuple(v) if isinstance(v, list) else v for k, v in base.items()}  # hashable, as the schema's tuples
    return dataclasses.replace(vdn.VDNConfig(**base), **changes)


class SemDiv:
    def __init__(self, env_name: str, env_kwargs: dict, cfg: SemDivConfig, llm_cfg: LLMConfig, vdn_cfg: dict,
                 run_dir: Path, seed: int = 0, log=print):
        self.env_name, self.cfg, self.run_dir, self.log = env_name, cfg, Path(run_dir), log
        self.env = jaxmarl_sem.make(env_name, **env_kwargs)
        self.agents = list(self.env.agents)
        self.ego, self.mates = self.agents[:1], self.agents[1:]  # the agent controls agent 0, teammates the rest
        self.client = LLMClient(llm_cfg, run_dir=self.run_dir)
        self.backend_label = (
            "offline catalogue (deterministic stand-in, NOT an LLM)" if llm_cfg.backend == "offline"
            else f"{llm_cfg.backend}:{llm_cfg.model}"
        )
        self.teammate_cfg = _vdn_config(vdn_cfg, total_env_steps=cfg.teammate_env_steps, controlled_agents=None)
        self.agent_cfg = _vdn_config(vdn_cfg, total_env_steps=cfg.agent_env_steps, controlled_agents=tuple(self.ego),
                                     num_heads=max(cfg.num_teammates, 1), head=0)
        if self.agent_cfg.num_envs % cfg.teammate_checkpoints:
            raise ValueError(f"vdn.num_envs={self.agent_cfg.num_envs} must be a multiple of "
                             f"semdiv.teammate_checkpoints={cfg.teammate_checkpoints} (the agent's envs are split "
                             "evenly between the teammate's checkpoints)")
        self.key = jax.random.PRNGKey(seed)
        self.records: list[Record] = []
        self.teammates: list[dict] = []  # per valid teammate: behaviour, checkpoints (params), self_play
        self.agent_params = None
        self.feedback: list[str] = []
        self.round = 0
        self.curves: dict[str, Any] = {}

    # --- LLM calls ---------------------------------------------------------

    def ask(self, messages, purpose: str) -> str | None:
        try:
            return self.client.complete(messages, purpose=purpose).text
        except LLMError as err:  # a failed request is recorded by the client; the run goes on
            self.log(f"  LLM request {purpose} failed: {err}")
            return None

    def propose(self) -> str | None:
        previous = [(r.behaviour, "valid" if r.valid else f"rejected: {r.reason}") for r in self.records]
        reply = self.ask(behaviour_prompt(self.env_name, previous, self.feedback), "semdiv/behaviour")
        if reply is None:
            return None
        try:
            return parse_behaviour(reply)
        except LLMError as err:
            self.log(f"  unusable behaviour reply: {err}")
            return None

    def write_reward(self, behaviour: str, extra_feedback: list[str]):
        feedback = list(extra_feedback)
        for _ in range(1 + self.cfg.reward_retries):
            reply = self.ask(reward_prompt(self.env_name, reward_api_text(self.env), behaviour, feedback),
                             "semdiv/reward")
            if reply is None:
                return None, "the reward request failed"
            try:
                return compile_reward(reply, self.env), ""
            except RewardRejected as err:
                feedback.append(f"[{err.stage}] {err}")
                self.log(f"  reward rejected ({err.stage}): {str(err)[:160]}")
        return None, f"bad code: {feedback[-1]}"

    def judge(self, behaviour: str, summaries: list[str]) -> tuple[bool, str]:
        reply = self.ask(alignment_prompt(self.env_name, behaviour, summaries), "semdiv/alignment")
        if reply is None:
            return False, "the alignment request failed"
        try:
            return parse_verdict(reply)
        except LLMError as err:
            return False, f"unusable alignment reply: {err}"

    # --- one round ---------------------------------------------------------

    def next_key(self):
        self.key, key = jax.random.split(self.key)
        return key

    def team_policy(self):
        return policy_of(self.teammate_cfg, self.env)

    def run_round(self) -> None:
        self.round += 1
        cfg = self.cfg
        pending = []
        for _ in range(cfg.candidates):
            behaviour = self.propose()
            if behaviour is None:
                continue
            if any(r.behaviour == behaviour for r in self.records):
                self.records.append(Record(self.round, behaviour, reason="not novel: proposed before"))
                self.feedback.append(f"'{behaviour}' was already proposed; propose a different behaviour.")
                continue
            record = Record(self.round, behaviour)
            self.records.append(record)
            pending.append(record)
        for attempt in range(1, cfg.max_attempts + 1):
            ready = []
            for record in pending:
                record.attempts = attempt
                feedback = [record.reason] if record.reason else []
                compiled, why = self.write_reward(record.behaviour, feedback)
                if compiled is None:
                    record.reason = why
                else:
                    record.reward_source, record.reason = compiled.source, ""
                    ready.append((record, compiled))
            if ready:
                self.train_and_verify(ready)
            pending = [r for r in pending if not r.valid and attempt < cfg.max_attempts]
            if not pending:
                break
        for record in [r for r in self.records if r.round == self.round and not r.valid]:
            self.feedback.append(f"'{record.behaviour}' was rejected: {record.reason}")

    def train_and_verify(self, ready) -> None:
        cfg, env = self.cfg, self.env
        self.log(f"  training {len(ready)} candidate teammate(s) for {cfg.teammate_env_steps} env steps each")
        checkpoints, metrics = train_teammates(env, [c.fn for _, c in ready], self.teammate_cfg,
                                               cfg.teammate_checkpoints, self.next_key())
        team = self.team_policy()
        for k, (record, compiled) in enumerate(ready):
            record_checkpoints = [jax.tree.map(lambda x: x[k], c) for c in checkpoints]
            self.curves[f"teammate {record.behaviour[:40]}"] = metrics["success"][k]
            final = record_checkpoints[-1]
            self_play = pair_metrics(env, team, final, None, None, cfg.eval_episodes, self.next_key())
            record.self_play = self_play
            reason = self.verify(record, compiled, team, record_checkpoints, self_play)
            if reason:
                record.reason = reason
                self.log(f"  rejected: {record.behaviour} ({reason})")
                continue
            record.valid, record.reason = True, ""
            self.log(f"  valid teammate {len(self.teammates)}: {record.behaviour}")
            self.add_teammate(record, record_checkpoints)

    def verify(self, record, compiled, team, checkpoints, self_play) -> str:
        cfg, env = self.cfg, self.env
        spread = generated_reward_spread(env, compiled.fn, team, checkpoints, 32, self.next_key())
        if spread < 1e-6:
            return "constant reward: the generated reward did not change during training"
        if self_play["success"] < cfg.success_threshold:
            return f"task not completed: self-play success {self_play['success']:.2f} < {cfg.success_threshold}"
        states, actions, length, _ = collect_jitted(env, team, checkpoints[-1], cfg.alignment_episodes,
                                                    self.next_key())
        summaries = [env.summarise_trajectory(*episode(states, actions, length, i))
                     for i in range(cfg.alignment_episodes)]
        aligned, why = self.judge(record.behaviour, summaries)
        if not aligned:
            return f"misaligned: {why or 'the judge did not see the behaviour'}"
        if self.teammates and self.agent_params is not None:
            partner, params = teammate_partner(env, self.teammate_cfg, self.mates, checkpoints[-1:], cfg.eval_episodes)
            returns = [
                pair_metrics(env, self.agent_policy(h), self.agent_params, partner, params, cfg.eval_episodes,
                             self.next_key())["return"]
                for h in range(len(self.teammates))
            ]
            best = max(returns)
            record.cross_play = best
            if best >= (1 - cfg.novelty_epsilon) * self_play["return"]:
                similar = self.teammates[int(np.argmax(returns))]["behaviour"]
                self.feedback.append(f"'{record.behaviour}' produced a teammate similar to '{similar}'")
                return (f"not novel: the agent already earns {best:.2f} with it, >= (1 - "
                        f"{cfg.novelty_epsilon}) x self-play {self_play['return']:.2f}")
        return ""

    # --- the agent ---------------------------------------------------------

    def agent_policy(self, head: int):
        return policy_of(dataclasses.replace(self.agent_cfg, head=head), self.env, tuple(self.ego))

    def add_teammate(self, record: Record, checkpoints) -> None:
        head = len(self.teammates)
        record.head = head
        self.teammates.append({"behaviour": record.behaviour, "checkpoints": checkpoints, "self_play": record.self_play})
        partner, params = teammate_partner(self.env, self.teammate_cfg, self.mates, checkpoints, self.agent_cfg.num_envs)
        self.log(f"  training agent head {head} for {self.cfg.agent_env_steps} env steps")
        self.agent_params, metrics = train_agent_head(
            self.env, self.agent_cfg, head, partner, params, self.next_key(), init_params=self.agent_params,
            extractor_l2=self.cfg.extractor_l2 if head > 0 else 0.0,
        )
        self.curves[f"agent head {head}"] = metrics["success"]

    # --- checkpoint / resume -------------------------------------------------

    def save(self) -> None:
        import orbax.checkpoint as ocp

        meta = {
            "round": self.round,
            "records": [dataclasses.asdict(r) for r in self.records],
            "feedback": self.feedback,
            "teammates": [{"behaviour": t["behaviour"], "self_play": t["self_play"]} for t in self.teammates],
            "key": np.asarray(self.key).tolist(),
            "backend": self.backend_label,
            "curves": {k: np.asarray(v).tolist() for k, v in self.curves.items()},
        }
        params = {"agent": self.agent_params, "teammates": [t["checkpoints"] for t in self.teammates]}
        with ocp.CheckpointManager((self.run_dir / "pipeline").resolve(),
                                   options=ocp.CheckpointManagerOptions(max_to_keep=2, create=True)) as manager:
            manager.save(self.round, args=ocp.args.Composite(params=ocp.args.StandardSave(params),
                                                              meta=ocp.args.JsonSave(meta)))
            manager.wait_until_finished()

    def restore(self) -> bool:
        import orbax.checkpoint as ocp

        directory = (self.run_dir / "pipeline").resolve()
        if not directory.exists():
            return False
        with ocp.CheckpointManager(directory) as manager:
            step = manager.latest_step()
            if step is None:
                return False
            restored = manager.restore(step, args=ocp.args.Composite(params=ocp.args.StandardRestore(),
                                                                      meta=ocp.args.JsonRestore()))
        meta, params = restored["meta"], restored["params"]
        self.round, self.feedback = meta["round"], meta["feedback"]
        self.records = [Record(**r) for r in meta["records"]]
        self.key = jnp.asarray(meta["key"], jnp.uint32)
        self.curves = {k: np.asarray(v) for k, v in meta["curves"].items()}
        self.agent_params = params["agent"]
        self.teammates = [{**t, "checkpoints": c} for t, c in zip(meta["teammates"], params["teammates"] or [])]
        self.log(f"resumed after round {self.round}: {len(self.teammates)} valid teammates")
        return True

    # --- the whole loop ----------------------------------------------------

    def run(self) -> dict:
        start = time.time()
        try:
            while len(self.teammates) < self.cfg.num_teammates and self.round < self.cfg.max_rounds:
                self.log(f"round {self.round + 1}: {len(self.teammates)}/{self.cfg.num_teammates} valid teammates")
                self.run_round()
                self.save()
        except BudgetExceeded as err:
            self.log(f"LLM budget exhausted, stopping generation: {err}")
        results = self.evaluate() if self.teammates else {}
        results["records"] = [dataclasses.asdict(r) for r in self.records]
        results["wall_s"] = time.time() - start
        results["llm"] = self.client.metrics()
        self.report(results)
        return results

    def evaluate(self) -> dict:
        """R1/R2 with the held-out test teammates, heads chosen by the LLM and by description similarity."""
        cfg, env = self.cfg, self.env
        heads = [t["behaviour"] for t in self.teammates]
        tests: list[Behaviour] = TEST_TEAMMATES.get(self.env_name, [])[: cfg.num_test_teammates]
        rows = []
        if not tests:
            return {"tests": rows}
        self.log(f"training {len(tests)} held-out test teammates")
        test_cfg = dataclasses.replace(self.teammate_cfg, total_env_steps=cfg.test_teammate_env_steps)
        fns = [compile_reward(b.reward_source, env).fn for b in tests]
        checkpoints, _ = train_teammates(env, fns, test_cfg, 1, self.next_key())
        for k, behaviour in enumerate(tests):
            params = jax.tree.map(lambda x: x[k], checkpoints[-1])
            partner, partner_params = teammate_partner(env, test_cfg, self.mates, [params], cfg.eval_episodes)
            oracle = pair_metrics(env, self.team_policy(), params, None, None, cfg.eval_episodes, self.next_key(),
                                  behaviour.predicate)
            reply = self.ask(head_prompt(self.env_name, heads, behaviour.text), "semdiv/select_head")
            try:
                llm_head = parse_head(reply, len(heads)) if reply is not None else 0
            except LLMError:
                llm_head = 0
            sim_head = similarity_head(behaviour.text, heads)
            row = {"teammate": behaviour.text, "oracle": oracle}
            for label, head in (("llm", llm_head), ("similarity", sim_head)):
                m = pair_metrics(env, self.agent_policy(head), self.agent_params, partner, partner_params,
                                 cfg.eval_episodes, self.next_key(), behaviour.predicate)
                row[label] = {"head": head, "r1": m["success"], "r2": m["r2"]}
            rows.append(row)
            self.log(f"  {behaviour.key}: LLM head {llm_head} R1 {row['llm']['r1']:.2f} R2 {row['llm']['r2']:.2f}")
        summary = {label: {"r1": float(np.mean([r[label]["r1"] for r in rows])),
                           "r2": float(np.mean([r[label]["r2"] for r in rows]))} for label in ("llm", "similarity")}
        summary["oracle"] = {"r1": float(np.mean([r["oracle"]["success"] for r in rows])),
                             "r2": float(np.mean([r["oracle"]["r2"] for r in rows]))}
        return {"tests": rows, "summary": summary}

    def report(self, results: dict) -> None:
        lines = [f"# SemDiv on {self.env_name}", "", f"LLM backend: {self.backend_label}", "",
                 "## Behaviours", "", "| round | behaviour | valid | reason | self-play success | cross-play |",
                 "| --- | --- | --- | --- | --- | --- |"]
        for r in self.records:
            sp = r.self_play.get("success")
            lines.append(f"| {r.round} | {r.behaviour} | {'yes' if r.valid else 'no'} | {r.reason or ''} | "
                         f"{'' if sp is None else f'{sp:.2f}'} | "
                         f"{'' if r.cross_play is None else f'{r.cross_play:.2f}'} |")
        if results.get("tests"):
            lines += ["", "## Held-out test teammates", "",
                      "| teammate | LLM head | R1 | R2 | similarity head | R1 | R2 | oracle R1 | oracle R2 |",
                      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
            for row in results["tests"]:
                lines.append(
                    f"| {row['teammate']} | {row['llm']['head']} | {row['llm']['r1']:.2f} | {row['llm']['r2']:.2f} | "
                    f"{row['similarity']['head']} | {row['similarity']['r1']:.2f} | {row['similarity']['r2']:.2f} | "
                    f"{row['oracle']['success']:.2f} | {row['oracle']['r2']:.2f} |")
            s = results["summary"]
            lines += ["", f"Mean: LLM head selection R1 {s['llm']['r1']:.2f}, R2 {s['llm']['r2']:.2f}; "
                          f"similarity R1 {s['similarity']['r1']:.2f}, R2 {s['similarity']['r2']:.2f}; "
                          f"oracle R1 {s['oracle']['r1']:.2f}, R2 {s['oracle']['r2']:.2f}."]
        lines += ["", f"LLM usage: {json.dumps(results.get('llm', {}))}", "", "![curves](curves.png)"]
        (self.run_dir / "report.md").write_text("\n".join(lines) + "\n")
        (self.run_dir / "results.json").write_text(json.dumps(results, indent=1, default=float))
        self.plot()

    def plot(self) -> None:
        """Training success of the teammates (left) and of each agent head (right), smoothed over 20 updates."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), dpi=80, sharey=True)
        for ax, prefix, title in ((axes[0], "teammate", "teammates (self-play)"), (axes[1], "agent", "agent heads")):
            for name, curve in self.curves.items():
                if not name.startswith(prefix):
                    continue
                y = np.asarray(curve, np.float64).reshape(-1)
                known = np.isfinite(y)
                window = np.ones(min(20, max(len(y), 1)))
                smooth = np.convolve(np.where(known, y, 0.0), window, "same") / np.maximum(
                    np.convolve(known.astype(float), window, "same"), 1e-9)
                ax.plot(smooth, label=name[len(prefix):].strip()[:48])
            ax.set(title=title, xlabel="update")
            ax.grid(alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=6)
        axes[0].set_ylabel("success (training episodes)")
        fig.tight_layout()
        fig.savefig(self.run_dir / "curves.png")
        plt.close(fig)


def load_semdiv_config(overrides: list[str]):
    from omegaconf import OmegaConf

    from jaxmarl_sem.config import _check_dataclass, _compose, env_kwargs

    raw = _compose(CONFIG_DIR, "semdiv", overrides)
    env_name, kwargs = env_kwargs(raw.env)
    semdiv = _check_dataclass(raw.semdiv, SemDivConfig, "semdiv")
    llm = LLMConfig.from_dict(OmegaConf.to_container(raw.llm, resolve=True))
    vdn_overrides = OmegaConf.to_container(raw.vdn, resolve=True)
    unknown = set(vdn_overrides) - {f.name for f in dataclasses.fields(vdn.VDNConfig)}
    if unknown:
        raise ValueError(f"unknown vdn keys {sorted(unknown)}; valid: {[f.name for f in dataclasses.fields(vdn.VDNConfig)]}")
    return raw, env_name, kwargs, semdiv, llm, vdn_overrides


def main(argv=None):
    from jaxmarl_sem.config import ConfigError

    argv = sys.argv[1:] if argv is None else argv
    try:
        raw, env_name, kwargs, cfg, llm_cfg, vdn_cfg = load_semdiv_config(argv)
    except (ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    run_dir = Path(raw.run_dir or f"runs/semdiv_{env_name}_{time.strftime('%Y%m%d-%H%M%S')}")
    run_dir.mkdir(parents=True, exist_ok=True)
    from omegaconf import OmegaConf

    if not (raw.resume and (run_dir / "config.yaml").exists()):
        (run_dir / "config.yaml").write_text(yaml.safe_dump(OmegaConf.to_container(raw, resolve=True), sort_keys=False))
    pipeline = SemDiv(env_name, kwargs, cfg, llm_cfg, vdn_cfg, run_dir, seed=int(raw.seed))
    if raw.resume:
        pipeline.restore()
    results = pipeline.run()
    print(f"report: {run_dir / 'report.md'}")
    return results


if __name__ == "__main__":
    main()
