# docs/beyond.md, "Baseline budget": the five budgeted baselines at the thresholds the
# importance section found best with the expert (teacher importance 0.25, student importance
# 0.05, Psi = 1), over advice budgets, against CCRL (no budget) and the autonomous learner.
#
#   ccrl sweep config/sweeps/beyond_budget.yaml --out /tmp/beyond/budget
description: Beyond the paper, the baselines' advice budget (world I, both views).
variants:
  - {label: Autonomous, method: {method: autonomous}}
  - {label: 'CCRL, no assessment', method: {method: ccrl, omega: inf}}
  - {label: 'CCRL, count Ω=1', method: {method: ccrl, omega: 1}}
  - label: 'Early advising, budget {budget}'
    method: {method: early}
    grid: {budget: [50, 100, 200, 300, 600, 1000, 2000, 5000, 10000]}
  - label: 'Importance advising (importance 0.25), budget {budget}'
    method: {method: importance, importance: 0.25}
    grid: {budget: [50, 100, 200, 300, 600, 1000, 2000, 5000, 10000]}
  - label: 'Mistake correcting (importance 0.25), budget {budget}'
    method: {method: mistake, importance: 0.25}
    grid: {budget: [50, 100, 200, 300, 600, 1000, 2000, 5000, 10000]}
  - label: 'Ask uncertain (Ψ=1), budget {budget}'
    method: {method: ask_uncertain, psi: 1}
    grid: {budget: [50, 100, 200, 300, 600, 1000, 2000, 5000, 10000]}
  - label: 'Ask important (student_importance 0.05), budget {budget}'
    method: {method: ask_important, student_importance: 0.05}
    grid: {budget: [50, 100, 200, 300, 600, 1000, 2000, 5000, 10000]}
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 1]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
