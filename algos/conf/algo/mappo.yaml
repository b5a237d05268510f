# MAPPO: parameter-shared actor, centralised critic on the env's global state.
critic: global
num_envs: 64
num_steps: 128
total_env_steps: 1000000
update_epochs: 4
num_minibatches: 4
lr: 0.00025
lr_schedule: linear
desired_kl: 0.01
gamma: 0.99
gae_lambda: 0.95
clip_eps: 0.2
value_clip_eps: 0.2
ent_coef: 0.01
vf_coef: 0.5
max_grad_norm: 0.5
normalize_advantages: true
actor_hidden: [64, 64]
critic_hidden: [64, 64]
activation: tanh
recurrent: false
network: mlp            # entity: Global Entity Encoder actor (envs with entity_view, e.g. SSL)
controlled_agents: null
league:                 # self-play league + dense-reward curriculum for two-team envs (algos/league.py)
  enabled: false
  pool_size: 4
  bot_fraction: 0.25
  join_win_rate: 0.6
  min_episodes: 16
  curriculum: true
  curriculum_win_rate: 0.5
  ema: 0.9
