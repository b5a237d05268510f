# @package algo
# SemDiv predator-prey: 25-step episodes.
num_envs: 128
num_steps: 25
total_env_steps: 3000000
lr: 0.001
