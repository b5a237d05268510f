# Cooperative Unknown Target game (envs/cut.py documents every key).
name: cut
n_robots: 2
n_targets: 2
vocab_size: 4
delta: 0.02
episode_length: 25
success_radius: 0.1
damping: 0.0              # v <- (1 - damping) v + dv; 0 is the paper's literal update (MPE uses 0.25)
observe_velocity: false   # append the robot's own velocity to the movement observation
