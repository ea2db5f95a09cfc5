# docs/beyond.md, "Advisor models (full view)": four variants against five advisor models.
#
#   ccrl sweep config/sweeps/beyond_models.yaml --out /tmp/beyond/models
description: Beyond the paper, advisor models (world I, full view).
variants:
  - {label: 'CCRL, count Ω=1', method: {method: ccrl, omega: 1}}
  - {label: 'CCRL, no assessment', method: {method: ccrl, omega: inf}}
  - {label: 'CCRL, trust', method: {method: ccrl, omega: inf, assessment: trust}}
  - {label: Mistake correcting, method: {method: mistake}}
advisors:
  - {label: 'softmax τ=0.01 (paper expert)', model: softmax, tau: 0.01}
  - {label: 'reliable ρ=0.8', model: reliable, rho: 0.8}
  - {label: 'reliable ρ=0.5', model: reliable, rho: 0.5}
  - {label: 'degrading τ 0.01→1', model: degrading, tau: 0.01, tau_end: 1}
  - {label: 'adversarial ρ=0.5', model: adversarial, rho: 0.5, tau: 0.01}
worlds: [I]
views: [full]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
