# python -m llm.semdiv [env=lbf|predator_prey] [semdiv.<key>=...] [llm.<key>=...] [vdn.<key>=...]
defaults:
  - env: lbf
  - _self_

hydra:
  searchpath:
    - pkg://algos.conf    # the env configs of the training entry points

seed: 0
run_dir: null             # default: runs/semdiv_<env>_<time>
resume: false             # continue the run in run_dir after its last saved iteration

semdiv:                   # llm/semdiv.py SemDivConfig
  num_teammates: 2
  max_rounds: 6
  candidates: 1
  max_attempts: 2
  reward_retries: 2
  teammate_env_steps: 200000
  agent_env_steps: 100000
  teammate_checkpoints: 4
  success_threshold: 0.3
  novelty_epsilon: 0.2
  extractor_l2: 500.0
  eval_episodes: 256
  alignment_episodes: 5
  num_test_teammates: 5
  test_teammate_env_steps: 200000

llm:                      # llm/config.py LLMConfig
  backend: offline        # offline (no key, no network; NOT an LLM) | litellm | local | scripted
  model: offline-catalogue
  mode: live
  budget_usd: 2.0

vdn:                      # overrides of algos/vdn.py VDNConfig for teammates and agent
  num_envs: 64
