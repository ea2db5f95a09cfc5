# World I of the paper: generated and calibrated by
#   python -m ccrl_ros.cli.calibrate I --out config/worlds/world_I.yaml
# (see ccrl_ros/core/worldgen.py and ccrl_ros/engine/calibrate.py).
name: I
size: 10
start: [6, 4, 9]
goal: [9, 1, 2]
optimal_length: 13
field_of_view:
  min: [7, 0, 1]
  max: [9, 3, 6]
obstacles:
- [0, 0, 2]
- [0, 0, 5]
- [0, 0, 8]
- [0, 2, 1]
- [0, 2, 7]
- [0, 3, 2]
- [0, 7, 7]
- [0, 8, 5]
- [1, 2, 0]
- [1, 3, 4]
- [1, 6, 8]
- [2, 5, 0]
- [2, 6, 2]
- [2, 8, 8]
- [3, 0, 9]
- [3, 7, 3]
- [3, 7, 4]
- [3, 7, 5]
- [3, 8, 5]
- [3, 8, 9]
- [4, 0, 8]
- [4, 5, 1]
- [4, 6, 4]
- [4, 7, 2]
- [5, 1, 1]
- [5, 1, 3]
- [5, 2, 0]
- [5, 2, 3]
- [5, 2, 8]
- [5, 2, 9]
- [5, 7, 0]
- [5, 7, 4]
- [5, 9, 6]
- [6, 0, 0]
- [6, 3, 0]
- [6, 3, 6]
- [6, 4, 1]
- [6, 5, 2]
- [6, 7, 5]
- [6, 8, 1]
- [6, 8, 8]
- [6, 9, 7]
- [6, 9, 8]
- [7, 1, 8]
- [7, 3, 1]
- [7, 4, 7]
- [7, 7, 4]
- [7, 9, 0]
- [8, 1, 1]
- [8, 1, 7]
- [8, 2, 9]
- [8, 3, 0]
- [8, 4, 2]
- [8, 6, 8]
- [8, 8, 5]
- [9, 1, 5]
- [9, 3, 7]
- [9, 6, 5]
- [9, 7, 9]
- [9, 9, 8]
generator: {seed: 0, attempt: 5, n_obstacles: 60, path_length: 13, fov_fraction: 0.5,
  method: ccrl_ros.core.worldgen.generate_layout}
calibration:
  target_sp: 63.0
  measured_sp: 64.75
  beta: 1.3
  sessions: 4000
  tolerance: 2.0
  session_seeds: ccrl_ros.core.rng.session_seed(0, 0, i)
  candidates:
  - {seed: 0, sp: 64.75}
  rules: EnvConfig and LearnerConfig defaults (collision restart, wall stay, alpha
    1, gamma 0.9)
