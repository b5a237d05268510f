# python -m algos.mappo [env=<name>] [algo=<variant>] [key=value ...]
defaults:
  - env: lbf
  - algo: mappo
  - logging: default
  - optional tuning: ${algo}_${env}   # per-(algo, env) settings, e.g. tuning/mappo_ssl_3v3.yaml
  - _self_

seed: 0
num_seeds: 1          # seeds vmapped in one jitted program
run_dir: null         # default: runs/<algo>_<env>_<time>
resume: false         # continue the run in run_dir (or the latest one) from its last checkpoint
