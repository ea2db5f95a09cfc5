# The paper's full design (Gil, Stern & Edan, III.E): every method, both worlds, both views,
# five advisor skills, 5 replications x 100 sessions of 200 episodes per combination.
#
#   ccrl sweep config/sweeps/paper.yaml --out out/paper
#
# 9,102 combinations (CCRL 280, IA 35, Combined 1,960 per world and view; autonomous 2),
# 4.55 M sessions, about 80 G agent steps (17.7 k per session, measured on a 2 x 2 session
# subsample of this grid): about 2 hours at the 11 M steps/s measured on a 2-core machine.
# The result is ~4.5 M rows: sessions.parquet ~40 MB, sessions.csv ~450 MB.
description: >-
  Lambda 0.01-0.9, Omega 1-7 and inf (no advice assessment, Figs. 3-4), Psi 0.1-1.5,
  tau 0.01 (expert), 0.1 (moderately expert), 0.3 (limited), 0.9 (novice), 1 (random);
  beta = the paper's best autonomous decay (1.3 world I, 0.7 world II); K = 5.
methods: [autonomous, ccrl, ia, combined]
worlds: [I, II]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 0.9, 1]
lam: [0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.9]
omega: [1, 2, 3, 4, 5, 6, 7, inf]
psi: [0.1, 0.3, 0.5, 0.7, 1.0, 1.3, 1.5]
beta: paper
replications: 5
sessions: 100
episodes: 200
seed: 2012
