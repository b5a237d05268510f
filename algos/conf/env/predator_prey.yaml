# Predator-prey with a small and a large prey, SemDiv configuration (envs/predator_prey.py documents every key).
name: predator_prey
num_predators: 2
num_small_prey: 1
num_large_prey: 1
num_obstacles: 2
time_limit: 25
large_prey_catchers: 2
small_prey_reward: 1.0
large_prey_reward: 3.0
end_on_capture: null      # null: true in capture mode, false in tag mode
prey_policy: heuristic    # heuristic | external (prey become agents)
reward_mode: capture      # capture | tag (simple_tag's rewards)
continuous_actions: false
prey_flee_radius: 0.75
prey_effort: 1.0
prey_noise: 0.3
damping: 0.25
dt: 0.1
contact_force: 100.0
contact_margin: 0.001
mass: 1.0
predator_size: 0.075
predator_accel: 3.0
predator_max_speed: 1.0
small_prey_size: 0.05
small_prey_accel: 4.0
small_prey_max_speed: 1.3
large_prey_size: 0.1
large_prey_accel: 3.0
large_prey_max_speed: 0.8
obstacle_size: 0.2
