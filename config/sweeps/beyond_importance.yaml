# docs/beyond.md, "Baseline importance thresholds": the teacher-importance threshold of
# importance advising and mistake correcting, the student-importance threshold of ask
# important (budget 300), against three references.
#
#   ccrl sweep config/sweeps/beyond_importance.yaml --out /tmp/beyond/importance
description: Beyond the paper, the baselines' importance thresholds (world I, both views).
variants:
  - {label: 'CCRL, no assessment (reference)', method: {method: ccrl, omega: inf}}
  - {label: Early advising (reference), method: {method: early}}
  - {label: 'Ask uncertain (Ψ=1) (reference)', method: {method: ask_uncertain, psi: 1}}
  - label: 'Importance advising, importance = {importance:g}'
    method: {method: importance}
    grid: {importance: [0.0, 0.1, 0.15, 0.25, 0.5, 1.0]}
  - label: 'Mistake correcting, importance = {importance:g}'
    method: {method: mistake}
    grid: {importance: [0.0, 0.1, 0.15, 0.25, 0.5, 1.0]}
  - label: 'Ask important, student_importance = {student_importance:g}'
    method: {method: ask_important}
    grid: {student_importance: [0.0, 0.05, 0.1, 0.25, 0.5, 1.0]}
worlds: [I]
views: [full, limited]
tau: [0.01, 0.1, 0.3, 1]
beta: paper
replications: 1
sessions: 300
episodes: 200
seed: 2012
