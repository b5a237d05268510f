# VDN: parameter-shared recurrent Q-network (PyMARL set-up), joint Q = sum of the agents' Q-values.
# algos/vdn.py documents every key.
num_envs: 64
num_steps: 2              # rollout length per update
total_env_steps: 300000
buffer_size: 50000        # time steps over all envs
batch_size: 32            # sampled sequences per gradient step
sample_sequence_length: 20
burn_in: null             # null: train only steps whose episode starts inside the sampled sequence
learning_starts: 2000     # env steps before the first gradient step
num_learner_updates: 1    # gradient steps per rollout
optimizer: adam           # adam | rmsprop
lr: 0.001
gamma: 0.99
max_grad_norm: 10.0
target_update_interval: 20  # gradient steps between target updates
tau: 1.0                  # 1: hard copy
double_q: true
epsilon_start: 1.0
epsilon_finish: 0.05
epsilon_anneal_steps: 30000
team_reward: mean         # mean | sum of the controlled agents' rewards
hidden: [64, 64, 64]      # MLP before the GRU (the GRU has hidden[-1] units)
head_hidden: [64, 64]
activation: relu
obs_last_action: true
obs_agent_id: true
num_heads: 1
head: 0
controlled_agents: null   # null: all agents
