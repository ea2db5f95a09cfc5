# docs/beyond.md, "Several advisors": an expert (tau 0.01) that sees the robot only inside
# the field of view and a novice (tau 1) that sees it everywhere (SessionConfig.advisors), and
# each alone. The last variant is the trust setting of "Trust parameters" that keeps the
# expert and rejects the random advisor about as fast as Omega = 1 (one advisor).
#
#   ccrl sweep config/sweeps/beyond_teams.yaml --out /tmp/beyond/teams
description: Beyond the paper, several advisors (world I).
variants:
  - {label: 'CCRL, count Ω=1', method: {method: ccrl, omega: 1}}
  - {label: 'CCRL, no assessment', method: {method: ccrl, omega: inf}}
  - {label: 'CCRL, trust', method: {method: ccrl, omega: inf, assessment: trust}}
  - {label: 'Combined, count Ω=1', method: {method: combined, omega: 1, psi: 1}}
  - {label: 'CCRL, count Ω=5', method: {method: ccrl, omega: 5}}
  - {label: 'CCRL, trust thr 0.45, λ 0.8, probe 10',
     method: {method: ccrl, omega: inf, assessment: trust, trust_threshold: 0.45,
              trust_forget: 0.8, trust_probe: 10}}
advisors:
  - label: expert (in view) + novice (everywhere)
    team: [{tau: 0.01, view: limited}, {tau: 1, view: full}]
  - {label: expert (in view) alone, team: [{tau: 0.01, view: limited}]}
  - {label: novice (everywhere) alone, team: [{tau: 1, view: full}]}
worlds: [I]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
