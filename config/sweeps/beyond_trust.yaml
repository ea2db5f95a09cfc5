# docs/beyond.md, "Trust parameters", one parameter at a time (the others at the MethodConfig
# defaults; the prior is symmetric, trust_b = trust_a), against the two references, the four
# skills and an advisor that improves (the degrading model run backwards, tau 1 -> 0.01).
#
#   ccrl sweep config/sweeps/beyond_trust.yaml --out /tmp/beyond/trust
description: Beyond the paper, the trust parameters one at a time (world I, both views).
variants:
  - {label: 'count Ω=1', method: {method: ccrl, omega: 1}}
  - {label: no assessment, method: {method: ccrl, omega: inf}}
  - label: 'trust_threshold = {trust_threshold:g}'
    method: {method: ccrl, omega: inf, assessment: trust}
    grid: {trust_threshold: [0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.75, 1.0]}
  - label: 'trust_a = {trust_a:g}'
    method: {method: ccrl, omega: inf, assessment: trust}
    grid: {trust_a: [0.1, 0.25, 0.5, 1.0, 2.0, 4.0]}
    same: {trust_b: trust_a}
  - label: 'trust_forget = {trust_forget:g}'
    method: {method: ccrl, omega: inf, assessment: trust}
    grid: {trust_forget: [0.5, 0.7, 0.8, 0.9, 0.95, 1.0]}
  - label: 'trust_probe = {trust_probe:g}'
    method: {method: ccrl, omega: inf, assessment: trust}
    grid: {trust_probe: [0, 3, 5, 10, 20, 50]}
advisors:
  - {label: '0.01', tau: 0.01}
  - {label: '0.1', tau: 0.1}
  - {label: '0.3', tau: 0.3}
  - {label: '1', tau: 1}
  - {label: improving, model: degrading, tau: 1, tau_end: 0.01}
worlds: [I]
views: [full, limited]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
