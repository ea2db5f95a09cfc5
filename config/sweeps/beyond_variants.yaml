# docs/beyond.md, "Full view" and "Limited view": every method variant against the paper's
# advisor skills, world I, both views, on the same session seeds (common random numbers).
#
#   ccrl sweep config/sweeps/beyond_variants.yaml --out /tmp/beyond/variants
#
# Read by `python -m ccrl_ros.studies.beyond` (docs/beyond.md says how); the schema of
# `variants` is in docs/sweeps.md. Baselines: budget 300 and importance 0.5 (the defaults).
description: Beyond the paper, the variants table (world I, both views, four skills).
variants:
  - {label: Autonomous, method: {method: autonomous}}
  - {label: 'CCRL, count Ω=1', method: {method: ccrl, omega: 1}}
  - {label: 'CCRL, no assessment', method: {method: ccrl, omega: inf}}
  - {label: 'CCRL, trust', method: {method: ccrl, omega: inf, assessment: trust}}
  - {label: 'CCRL, trust, no probes',
     method: {method: ccrl, omega: inf, assessment: trust, trust_probe: 0}}
  - {label: 'Combined, count Ω=1', method: {method: combined, omega: 1, psi: 1}}
  - {label: 'Combined, trust', method: {method: combined, omega: inf, psi: 1, assessment: trust}}
  - {label: 'IA (Ψ=1)', method: {method: ia, psi: 1}}
  - {label: Early advising, method: {method: early}}
  - {label: Importance advising, method: {method: importance}}
  - {label: Mistake correcting, method: {method: mistake}}
  - {label: 'Ask uncertain (Ψ=1)', method: {method: ask_uncertain, psi: 1}}
  - {label: Ask important, method: {method: ask_important}}
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 1]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
