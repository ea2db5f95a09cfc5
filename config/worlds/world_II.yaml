# World II of the paper: generated and calibrated by
#   python -m ccrl_ros.cli.calibrate II --out config/worlds/world_II.yaml
# (see ccrl_ros/core/worldgen.py and ccrl_ros/engine/calibrate.py).
name: II
size: 10
start: [1, 5, 9]
goal: [7, 0, 4]
optimal_length: 16
field_of_view:
  min: [4, 0, 3]
  max: [8, 2, 6]
obstacles:
- [0, 0, 4]
- [0, 1, 5]
- [0, 1, 6]
- [0, 1, 9]
- [0, 2, 5]
- [0, 3, 6]
- [0, 5, 8]
- [0, 6, 0]
- [0, 6, 2]
- [0, 8, 5]
- [0, 9, 9]
- [1, 0, 5]
- [1, 1, 9]
- [1, 4, 1]
- [1, 5, 2]
- [1, 5, 5]
- [1, 6, 8]
- [1, 7, 9]
- [1, 9, 0]
- [2, 0, 0]
- [2, 2, 5]
- [2, 2, 6]
- [2, 2, 8]
- [2, 3, 6]
- [2, 3, 7]
- [2, 4, 2]
- [2, 5, 3]
- [2, 5, 4]
- [2, 6, 3]
- [2, 7, 2]
- [2, 8, 3]
- [2, 8, 9]
- [2, 9, 0]
- [3, 0, 6]
- [3, 0, 7]
- [3, 1, 4]
- [3, 2, 3]
- [3, 4, 9]
- [3, 5, 3]
- [3, 6, 3]
- [3, 7, 0]
- [3, 7, 6]
- [3, 8, 9]
- [4, 0, 3]
- [4, 0, 9]
- [4, 2, 3]
- [4, 2, 5]
- [4, 3, 2]
- [4, 4, 5]
- [4, 4, 7]
- [4, 7, 6]
- [5, 0, 9]
- [5, 1, 4]
- [5, 3, 5]
- [5, 4, 2]
- [5, 4, 9]
- [5, 5, 0]
- [5, 6, 9]
- [5, 8, 6]
- [5, 9, 3]
- [5, 9, 6]
- [6, 3, 0]
- [6, 3, 6]
- [6, 3, 7]
- [6, 4, 4]
- [6, 4, 7]
- [6, 5, 5]
- [6, 5, 6]
- [6, 5, 9]
- [7, 1, 8]
- [7, 2, 8]
- [7, 3, 1]
- [7, 4, 2]
- [7, 4, 6]
- [7, 4, 7]
- [7, 6, 4]
- [7, 7, 0]
- [7, 8, 1]
- [7, 8, 2]
- [7, 8, 6]
- [7, 9, 3]
- [7, 9, 9]
- [8, 0, 0]
- [8, 0, 2]
- [8, 0, 5]
- [8, 1, 7]
- [8, 2, 4]
- [8, 3, 0]
- [8, 6, 1]
- [8, 7, 3]
- [8, 7, 8]
- [8, 9, 4]
- [9, 1, 6]
- [9, 2, 1]
- [9, 3, 9]
- [9, 4, 9]
- [9, 5, 4]
- [9, 5, 9]
- [9, 8, 0]
- [9, 9, 8]
generator: {seed: 37, attempt: 0, n_obstacles: 100, path_length: 16, fov_fraction: 0.5,
  method: ccrl_ros.core.worldgen.generate_layout}
calibration:
  target_sp: 37.0
  measured_sp: 37.5
  beta: 0.7
  sessions: 4000
  tolerance: 2.0
  session_seeds: ccrl_ros.core.rng.session_seed(0, 0, i)
  candidates:
  - {seed: 0, sp: 3.85}
  - {seed: 1, sp: 16.4}
  - {seed: 2, sp: 7.38}
  - {seed: 3, sp: 63.52}
  - {seed: 4, sp: 1.35}
  - {seed: 5, sp: 2.4}
  - {seed: 6, sp: 0.47}
  - {seed: 7, sp: 2.27}
  - {seed: 8, sp: 6.08}
  - {seed: 9, sp: 21.32}
  - {seed: 10, sp: 34.7}
  - {seed: 11, sp: 1.35}
  - {seed: 12, sp: 7.2}
  - {seed: 13, sp: 11.62}
  - {seed: 14, sp: 0.57}
  - {seed: 15, sp: 29.65}
  - {seed: 16, sp: 2.0}
  - {seed: 17, sp: 26.62}
  - {seed: 18, sp: 3.82}
  - {seed: 19, sp: 0.3}
  - {seed: 20, sp: 4.17}
  - {seed: 21, sp: 3.98}
  - {seed: 22, sp: 0.88}
  - {seed: 23, sp: 2.02}
  - {seed: 24, sp: 30.38}
  - {seed: 25, sp: 61.05}
  - {seed: 26, sp: 3.48}
  - {seed: 27, sp: 11.97}
  - {seed: 28, sp: 25.6}
  - {seed: 29, sp: 2.0}
  - {seed: 30, sp: 10.57}
  - {seed: 31, sp: 4.32}
  - {seed: 32, sp: 2.73}
  - {seed: 33, sp: 5.62}
  - {seed: 34, sp: 5.6}
  - {seed: 35, sp: 41.95}
  - {seed: 36, sp: 48.35}
  - {seed: 37, sp: 37.5}
  rules: EnvConfig and LearnerConfig defaults (collision restart, wall stay, alpha
    1, gamma 0.9)
