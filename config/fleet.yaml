# A fleet for `ccrl launch config/fleet.yaml`: N robots, each with its own simulator, learner and
# supervisor under /robot_1 .. /robot_N, sharing one advisor (/fleet/request_advice) and one
# recorder (one bag for the whole fleet). Robot i runs seed `seed + i - 1`; the shared advisor
# answers each with that robot's advice stream, so every robot's session is its reference
# session. `--robots N` overrides the count. On this 2-core machine 8 robots are 26 processes:
# see docs/performance.md (## Fleet) and benchmarks/fleet.py.
session:
  world: I
  episodes: 40
  seed: 0
  learner:
    beta: 1.3
  advisor:
    tau: 0.3
    view: full
  method:
    method: ccrl
    k: 3
robots: 8
advisor: simulated          # one advisor node for the fleet (teleop: one person for all)
advisor_service: /fleet/request_advice
record: true
restart: true               # restart a dead advisor/supervisor, resume a dead learner
out_dir: ccrl_runs
ready_timeout: 180.0        # 26 processes start on two cores
nodes:
  learner:
    advice_timeout: 10.0    # a loaded machine: a slow answer is still an answer
    step_timeout: 30.0
    supervisor_timeout: 30.0
