# docs/beyond.md, "Trust parameters", the grid: every combination of the trust parameters
# (trust_b = trust_a), searched for a setting that keeps the expert and rejects the random
# advisor. Its references are the two of config/sweeps/beyond_trust.yaml (same seeds).
#
#   ccrl sweep config/sweeps/beyond_trust_grid.yaml --out /tmp/beyond/trust_grid
description: Beyond the paper, the trust-parameter grid (world I, both views, four skills).
variants:
  - label: 'thr {trust_threshold:g}, a=b {trust_a:g}, λ {trust_forget:g}, probe {trust_probe}'
    method: {method: ccrl, omega: inf, assessment: trust}
    grid:
      trust_threshold: [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6]
      trust_a: [0.25, 0.5, 1.0, 2.0, 4.0]
      trust_forget: [0.5, 0.7, 0.8, 0.9, 0.95, 1.0]
      trust_probe: [0, 10]
    same: {trust_b: trust_a}
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 1]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
