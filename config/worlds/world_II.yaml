# World II of the paper: generated and calibrated by
#   python -m ccrl_ros.engine.calibrate II --out config/worlds/world_II.yaml
# (see ccrl_ros/core/worldgen.py and ccrl_ros/engine/calibrate.py).
name: II
size: 10
start: [8, 0, 9]
goal: [1, 8, 8]
optimal_length: 16
field_of_view:
  min: [0, 4, 7]
  max: [5, 9, 9]
obstacles:
- [0, 1, 4]
- [0, 2, 5]
- [0, 4, 5]
- [0, 5, 5]
- [0, 9, 2]
- [0, 9, 9]
- [1, 0, 4]
- [1, 0, 7]
- [1, 1, 7]
- [1, 6, 5]
- [1, 6, 6]
- [1, 7, 6]
- [1, 8, 3]
- [1, 9, 3]
- [2, 0, 6]
- [2, 1, 5]
- [2, 2, 8]
- [2, 3, 2]
- [2, 4, 8]
- [2, 6, 3]
- [2, 7, 0]
- [2, 7, 2]
- [2, 9, 2]
- [2, 9, 8]
- [2, 9, 9]
- [3, 0, 2]
- [3, 1, 3]
- [3, 2, 2]
- [3, 4, 2]
- [3, 4, 4]
- [3, 4, 9]
- [3, 5, 4]
- [3, 5, 5]
- [3, 6, 3]
- [3, 7, 2]
- [3, 7, 3]
- [3, 7, 4]
- [3, 8, 2]
- [3, 9, 6]
- [4, 0, 2]
- [4, 1, 8]
- [4, 1, 9]
- [4, 2, 3]
- [4, 2, 4]
- [4, 3, 0]
- [4, 6, 7]
- [4, 7, 7]
- [4, 9, 1]
- [4, 9, 5]
- [5, 0, 0]
- [5, 0, 1]
- [5, 2, 6]
- [5, 3, 6]
- [5, 4, 8]
- [5, 6, 9]
- [6, 1, 7]
- [6, 2, 2]
- [6, 6, 4]
- [6, 7, 2]
- [6, 8, 7]
- [7, 0, 1]
- [7, 0, 4]
- [7, 2, 6]
- [7, 3, 3]
- [7, 5, 7]
- [7, 5, 8]
- [7, 7, 4]
- [7, 7, 5]
- [7, 8, 2]
- [7, 8, 5]
- [7, 8, 6]
- [7, 8, 9]
- [8, 0, 0]
- [8, 1, 4]
- [8, 1, 7]
- [8, 2, 6]
- [8, 2, 8]
- [8, 3, 4]
- [8, 3, 9]
- [8, 4, 0]
- [8, 4, 4]
- [8, 4, 9]
- [8, 5, 2]
- [8, 7, 3]
- [8, 7, 5]
- [8, 8, 5]
- [8, 8, 8]
- [8, 8, 9]
- [8, 9, 2]
- [8, 9, 3]
- [9, 0, 8]
- [9, 1, 3]
- [9, 1, 4]
- [9, 2, 0]
- [9, 3, 6]
- [9, 4, 4]
- [9, 6, 3]
- [9, 6, 8]
- [9, 7, 1]
- [9, 8, 3]
generator: {seed: 10, attempt: 6, n_obstacles: 100, path_length: 16, fov_fraction: 0.5,
  method: ccrl_ros.core.worldgen.generate_layout}
calibration:
  target_sp: 37.0
  measured_sp: 36.6
  beta: 0.7
  sessions: 500
  tolerance: 2.0
  session_seeds: ccrl_ros.core.rng.session_seed(0, 0, i)
  candidates:
  - {seed: 0, sp: 3.4}
  - {seed: 1, sp: 15.2}
  - {seed: 2, sp: 8.4}
  - {seed: 3, sp: 64.4}
  - {seed: 4, sp: 1.8}
  - {seed: 5, sp: 3.0}
  - {seed: 6, sp: 0.2}
  - {seed: 7, sp: 3.0}
  - {seed: 8, sp: 6.6}
  - {seed: 9, sp: 20.8}
  - {seed: 10, sp: 36.6}
  rules: EnvConfig and LearnerConfig defaults (collision restart, wall stay, alpha
    1, gamma 0.9)
