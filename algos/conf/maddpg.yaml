# python -m algos.maddpg [env=<name>] [algo=<variant>] [key=value ...]
defaults:
  - env: cut
  - algo: maddpg
  - logging: default
  - _self_

seed: 0
num_seeds: 1          # seeds vmapped in one jitted program
run_dir: null         # default: runs/<algo>_<env>_<time>
resume: false         # continue the run in run_dir (or the latest one) from its last checkpoint
