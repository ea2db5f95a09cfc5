# Beyond the paper (issue 7): the trust assessment and the budgeted action-advising baselines,
# world I, both views, every advisor skill of the paper's tables.
#
#   ccrl sweep config/sweeps/beyond.yaml --out /tmp/beyond
#
# ccrl and combined run with assessment: trust (the method override below; the baselines do
# not use it). Their count-assessment counterparts are in config/sweeps/reproduction.yaml,
# whose sessions have the same seeds (same seed, replication, session): paired comparisons.
# docs/beyond.md's tables come from the sweeps config/sweeps/beyond_*.yaml instead (named
# variants; `python -m ccrl_ros.studies.beyond`).
description: Trust assessment and action-advising baselines, world I, both views.
methods: [autonomous, ccrl, combined, ia, early, importance, mistake, ask_uncertain,
          ask_important]
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 1]
lam: 0.05
omega: inf
psi: 0.3
beta: paper
replications: 2
sessions: 100
episodes: 200
seed: 2012
method:
  assessment: trust
  budget: 300
