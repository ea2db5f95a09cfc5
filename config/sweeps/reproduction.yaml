# The reproduction run behind docs/reproduction.md (issue 2): the part of the paper's design
# (Gil, Stern & Edan, III.E) that Tables I/II and Figs. 3/4 need, on world I.
#
#   ccrl sweep config/sweeps/reproduction.yaml --out /work/out/reproduction
#   python -m ccrl_ros.studies.reproduction /work/out/reproduction --run-extras \
#       --out docs/reproduction.md
#
# Tables I (full view) and II (limited view): CCRL, IA and Combined at every Lambda, Omega and
# Psi value the tables show (Lambda 0.01 0.05 0.2 0.3 0.5 0.9; Omega 1 and 7; Psi 0.1 0.3 0.7
# 1 1.3), plus Omega = inf (no advice assessment), and all five advisor skills.
# Figs. 3/4 (limited view, Lambda = 0.05, Omega = inf and 1) and the autonomous baseline of
# world I are part of this grid. World II (autonomous baseline and expert CCRL) and the
# alternative-rule sweeps run as small extra sweeps derived from this file by --run-extras
# (ccrl_ros/studies/reproduction.py, EXTRAS): a sweep file is one grid, and world II in this
# grid would double it.
#
# 1,131 combinations (CCRL 180, IA 50, Combined 900, autonomous 1) x 5 x 100 sessions of 200
# episodes = 565,500 sessions, 7.84 G agent steps (13.9 k per session). Measured on the shared
# 2-core machine with the numba engine: 7.1 min at 18.4 M steps/s, report 9 s; at the 10 M
# steps/s of a busier machine it takes 13 min, at load 7-8 (nice 10) 18.4 min at 7.1 M steps/s.
# The extras add 0.6 G steps (about 1 min).
description: >-
  Reproduction of Tables I/II and Figs. 3/4 (world I, full and limited view): Lambda
  0.01-0.9, Omega 1, 7 and inf, Psi 0.1-1.3, tau 0.01 (expert), 0.1 (moderately expert),
  0.3 (limited), 0.9 (novice), 1 (random); beta = 1.3; K = 5.
methods: [autonomous, ccrl, ia, combined]
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 0.9, 1]
lam: [0.01, 0.05, 0.2, 0.3, 0.5, 0.9]
omega: [1, 7, inf]
psi: [0.1, 0.3, 0.7, 1.0, 1.3]
beta: paper
replications: 5
sessions: 100
episodes: 200
seed: 2012
