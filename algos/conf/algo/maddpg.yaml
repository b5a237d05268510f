# MADDPG (discrete actions, straight-through Gumbel-Softmax), one actor and critic per agent.
# Defaults: the CUT paper's Table 1 / section 4.2; tau and actor_logit_reg from the original MADDPG code.
num_envs: 32
num_steps: 25             # env steps per update; 25 x 32 = one CUT episode per environment
total_episodes: 20000
episode_steps: null       # steps per episode for the budget; null: the env's episode_length / time_limit
updates_per_rollout: 8    # gradient steps per update: one per 100 transitions, as the original MADDPG
batch_size: 512
buffer_size: 1000000      # transitions (capped at the run's total transitions: nothing is evicted either way)
learning_starts: 12800    # transitions before the first gradient step (batch_size x 25, as the original)
actor_lr: 0.01
critic_lr: 0.01
max_grad_norm: 0.5
gamma: 0.95
tau: 0.01
gumbel_temperature: 1.0
actor_logit_reg: 0.001
actor_hidden: [64, 64]
critic_hidden: [64, 64]
activation: relu
critic_input: obs         # obs: all agents' observations (MADDPG); global: env.get_global_state
controlled_agents: null   # default: all agents (all but comm_* with handmade_comm)
handmade_comm: null       # CUT baselines: opt | nocomm communication-agents, only movement learned
