# A quick look at every method: ~2 minutes on a 2-core machine with the numba engine.
#
#   ccrl sweep config/sweeps/quick.yaml --out out/quick
#
# 170 combinations x 5 replications x 50 sessions = 42,500 sessions of 200 episodes,
# about 0.7 G agent steps (~16 k per session). Measured on a busy 2-core machine: 60-66 s of
# simulation (10-12 M steps/s, JIT compilation included) and 10-15 s for the tables and
# plots, 75-90 s in all.
description: >-
  All four methods on both worlds and views; expert, limited and random advisors; advice
  assessment on (Omega = 1) and off (Omega = inf); half the paper's sessions per replication.
methods: [autonomous, ccrl, ia, combined]
worlds: [I, II]
views: [full, limited]
tau: [0.01, 0.3, 1]
lam: [0.05, 0.3]
omega: [1, inf]
psi: [0.3, 1.0]
beta: paper
replications: 5
sessions: 50
episodes: 200
seed: 2012
