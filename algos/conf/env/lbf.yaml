# Level-Based Foraging, SemDiv configuration (envs/lbf.py documents every key).
name: lbf
grid_size: 6
num_agents: 2
num_food: 4
sight: null              # null: the whole grid
time_limit: 9
min_agent_level: 1
max_agent_level: 1
min_food_level: 2
max_food_level: 2
force_coop: false
food_positions: [[0, 0], [0, 5], [5, 0], [5, 5]]   # null: random, lbforaging rules
agent_spawn_cells: [[2, 2], [2, 3], [3, 2], [3, 3]] # null: anywhere
end_on_first_food: true
collect_reward: 1.0      # shared reward per food; null: lbforaging's level-weighted reward
normalize_reward: true
penalty: 0.0
