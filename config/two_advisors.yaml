# A `ccrl launch` system with two advisors (issue 7): an expert that sees the robot only in
# the field of view and a novice that answers everywhere. `ccrl launch` starts one advisor
# node per advisor (advisor_0, advisor_1, each serving advisor_<i>/request_advice); the
# supervisor assesses each on its own and ranks them every episode; the learner asks the one
# it trusts most that can answer. Run: ccrl launch config/two_advisors.yaml
session:
  world: I
  episodes: 200
  seed: 0
  learner:
    beta: 1.3
  advisors:
    - {tau: 0.01, view: limited}    # advisor 0: expert, field of view only
    - {tau: 1.0, view: full}        # advisor 1: novice, everywhere
  method:
    method: ccrl
    lam: 0.05
    omega: 5.0                      # per advisor: refused after more than 5 misleads
    assessment: count               # or trust (trust_* fields)
seeds: 1
record: true
out_dir: ccrl_runs
