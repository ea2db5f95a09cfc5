"""``ccrl launch``: the ROS 2 node system as separate processes, session by session.

docs/launcher.md describes what it does (a session's folder, the start, the ordered stop,
restarts, ``--resume``, fleets); docs/reliability.md the faults it handles. Its modules:

* ``system``: the system file, every key a typed field (``SystemConfig``, ``load_system``);
* ``processes``: one node process, its command line and environment, stopping them;
* ``readiness``: nodes up, the recorders subscribed to every topic, each learner's ``~/start``;
* ``sessions``: one session's processes (``Launch``) and the loop over the seeds;
* ``cli``: the command line.

rclpy is imported only once a session runs (``ccrl`` imports every sub-command).
"""
