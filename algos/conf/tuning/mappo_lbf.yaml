# @package algo
# SemDiv LBF: episodes of at most 9 steps; short rollouts and a larger step size learn it in ~1e5 steps.
num_envs: 64
num_steps: 16
total_env_steps: 500000
lr: 0.001
