# Parameters of the ccrl_ros nodes: every node reads this one file, each in a terminal of its own
# (the order does not matter; the learner waits for the others, recorder included):
#   ros2 run ccrl_ros simulator  --ros-args --params-file <this file>
#   ros2 run ccrl_ros supervisor --ros-args --params-file <this file>
#   ros2 run ccrl_ros advisor    --ros-args --params-file <this file>   (a person: teleop_advisor)
#   ros2 run ccrl_ros recorder   --ros-args --params-file <this file>
#   ros2 run ccrl_ros learner    --ros-args --params-file <this file>
# When the learner has finished, the other nodes exit too and the bag is closed.
#
# One section, keyed /**: every node reads the same session, and declares only the parameters
# it uses (SessionConfig names, nested sections dotted; node-only ones below), ignoring the
# rest. A `-p name:=value` given after --params-file wins for every key, for the node it is
# given to (rcl ranks a node-specific section such as /**/learner above any -p: none here).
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
    # `advisor`; start one advisor node per advisor with -r __node:=advisor_<i> -p index:=<i>
    # (each serves advisor_<i>/request_advice). ccrl launch and `ros2 launch ... advisors:=N`
    # do that.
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

    # --- node-only parameters (defaults shown; read-only while running unless marked) ----
    # simulator, supervisor, advisor, teleop_advisor, recorder:
    exit_after_session: true  # exit 0 when the learner's session is over; false: serve the next
    # learner:
    record: true              # wait for the recorder (a complete bag); false: run without one
    wait_for_start: false     # hold the session until ~/start is called (ccrl launch does)
    peer_timeout: 60.0        # (settable) give up waiting for the other nodes after this long
    advice_timeout: 60.0      # (settable) then the step is taken alone (advice unavailable)
    step_timeout: 10.0        # (settable) no observation this long: the simulator is gone, exit 1
    supervisor_timeout: 5.0   # (settable) no decision this long: learn the episode autonomously
    checkpoint_path: ''       # Q table + session state after every episode (for --resume)
    resume: false             # continue checkpoint_path's session (same as --resume)
    results_path: ''
    readers: 1                # readers action and episode_summary need at least, besides record
    log_every: 25             # (settable)
    launched_by: ''           # '': started by hand (the waiting learner says how to start the
                              # others); a launch file sets its name (it starts them itself)
    # simulator:
    robot_marker_period: 0.1
    observation_readers: 1    # readers the first observation waits for at least
    readers_timeout: 5.0      # (settable) below the learner's step_timeout
    # teleop_advisor:
    cmd_topic: cmd_vel
    twist_type: twist         # twist | stamped | both (stamped on <cmd_topic>_stamped)
    timeout: 30.0
    frame_id: ''              # if set, a TwistStamped must be in this frame
    deadband: 0.05
    threads: 4
    # recorder:
    bag_path: ''              # empty: rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory
    close_timeout: 10.0       # after the session's end, wait this long at most for its nodes
