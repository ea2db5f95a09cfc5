# The default system of `ccrl launch`: world I, CCRL, an expert simulated advisor, a short
# session. Every key is optional; `ccrl launch --help` lists the flags that override them.
session:                  # SessionConfig fields, as in `ccrl run --config`
  world: I
  episodes: 200           # the paper's session length; about 10 s over ROS here
  seed: 0
  learner:
    beta: 1.3             # the paper's best decay for world I
  advisor:
    tau: 0.01             # expert
    view: full
  method:
    method: ccrl
    lam: 0.05
    omega: 1.0
seeds: 1                  # sessions seed, seed+1, ...: one set of processes and one bag each
robots: 1                 # N > 1: a fleet /robot_1../robot_N sharing one advisor (config/fleet.yaml)
advisor: simulated        # simulated (advisor node) | teleop (teleop_advisor: a person) |
                          # external (none started: advisor_service is served by someone else)
advisor_service: ''       # '' = <namespace>/request_advice (a fleet: /fleet/request_advice)
restart: true             # restart a dead advisor/supervisor, resume a dead learner (--no-restart)
max_restarts: 3           # per node and session
record: true              # start the recorder: <out_dir>/<session>/bag
out_dir: ccrl_runs        # one folder per session: bag/, results.json, params.yaml, logs/
namespace: /ccrl
discovery: localhost      # localhost (this machine) | subnet (the local network: a teleop
                          # station or advisor elsewhere can join; docs/reliability.md)
static_peers: []          # hosts to discover by unicast (ROS_STATIC_PEERS), e.g. [teleop-pc]
ready_timeout: 60.0       # seconds for every node to come up and the recorder to subscribe
session_timeout: .inf     # seconds for a whole session
nodes:                    # node-only parameters (see config/ccrl_nodes.yaml)
  simulator:
    robot_marker_period: 0.1
  teleop_advisor:
    cmd_topic: cmd_vel
    twist_type: twist
    timeout: 30.0
