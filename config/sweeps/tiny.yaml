# A seconds-long sweep for the tests and for trying the tool chain (reference engine):
#
#   ccrl sweep config/sweeps/tiny.yaml --out /tmp/tiny --engine reference
#
# 21 combinations x 2 replications x 2 sessions = 84 sessions of 30 episodes.
description: Every method, world I, both views, expert and random advisor; short sessions.
methods: [autonomous, ccrl, ia, combined]
worlds: [I]
views: [full, limited]
tau: [0.01, 1]
lam: 0.05
omega: [1, inf]
psi: 0.3
beta: paper
replications: 2
sessions: 2
episodes: 30
seed: 7
