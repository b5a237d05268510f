# @package algo
# Same as mappo_ssl_3v3 for ssl_2v2. TRAPS (section 2.5): MAPPO with a Global Entity Encoder actor, 3 x 128 ELU MLPs, adaptive-KL learning
# rate from 1e-3, gamma 0.99, lambda 0.95, entropy 0.003, clip 0.2; self-play league and dense-reward curriculum.
num_envs: 1024
num_steps: 64
total_env_steps: 50000000
update_epochs: 5
num_minibatches: 4
lr: 0.001
lr_schedule: adaptive_kl
desired_kl: 0.01
gamma: 0.99
gae_lambda: 0.95
clip_eps: 0.2
ent_coef: 0.003
actor_hidden: [128, 128, 128]
critic_hidden: [128, 128, 128]
activation: elu
network: entity
league:
  enabled: true
  pool_size: 4
  bot_fraction: 0.25
