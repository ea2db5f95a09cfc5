# Parameters of the ccrl_ros nodes (ros2 run ccrl_ros <node> --ros-args --params-file this).
# Keyed /** so every node of the system reads the same session: each node declares only the
# fields it uses (SessionConfig names, nested sections dotted) and ignores the rest.
# Doubles must be written with a decimal point (YAML reads 1 as an integer: refused).
/**:
  ros__parameters:
    world: I                  # I, II or a world file path
    episodes: 40
    seed: 0
    sp_definition: final_episode
    env:
      collision: restart      # restart | terminate
      wall: stay              # stay | collide
      max_steps: 200
      reward_goal: 1.5
      reward_collision: -1.0
      reward_step: -0.1
    learner:
      alpha: 1.0
      gamma: 0.9
      beta: 1.3               # paper: 1.3 world I, 0.7 world II
    advisor:
      tau: 0.01               # expert
      view: full              # full | limited
      gamma: 0.9
      model: softmax          # softmax | reliable | degrading | adversarial
    # Several advisors: n_advisors: 2 and a section advisor_1 (advisor_2, advisor_3) like
    # `advisor`; start one advisor node per advisor with -p index:=<i> (each serves
    # advisor_<i>/request_advice). ccrl launch and `ros2 launch ... advisors:=N` do that.
    n_advisors: 1
    method:
      method: ccrl            # autonomous | ccrl | ia | combined (or a budgeted baseline:
                              # early | importance | mistake | ask_uncertain | ask_important)
      lam: 0.05
      omega: 1.0              # .inf = never refuse advice
      psi: 1.0
      k: 5
      warmup: autonomous
      convergence: goal
      convergence_sticky: true
      mislead_needs_help: true
      failed_cost: max_steps

# Node-only parameters (defaults shown); "/**/name" matches the node in any namespace.
# rcl gives these node-specific entries precedence over a command-line `-p name:=value` (which
# applies to every node): to change one from the command line, drop it here or pass a second
# --params-file with the same "/**/name" key (the later file wins).
/**/learner:
  ros__parameters:
    wait_for_start: false
    peer_timeout: 60.0
    advice_timeout: 60.0      # then the step is taken alone (advice unavailable)
    step_timeout: 10.0        # no observation this long: the simulator is gone, exit 1
    supervisor_timeout: 5.0   # no decision this long: learn the episode autonomously
    checkpoint_path: ''       # Q table + session state after every episode (for --resume)
    resume: false             # continue checkpoint_path's session (same as --resume)
    results_path: ''
    readers: 1                # 2 with a recorder: it must be matched before the first step
    log_every: 25
/**/simulator:
  ros__parameters:
    robot_marker_period: 0.1
    observation_readers: 1    # 2 with a recorder (the first observation waits for it)
    readers_timeout: 5.0      # below the learner's step_timeout
/**/teleop_advisor:
  ros__parameters:
    cmd_topic: cmd_vel
    twist_type: twist         # twist | stamped | both (stamped on <cmd_topic>_stamped)
    timeout: 30.0
    frame_id: ''              # if set, a TwistStamped must be in this frame
    deadband: 0.05
    threads: 4
