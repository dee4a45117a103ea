"""The whole system in one process, without ROS: trajectory or teleop -> TPIK -> servo.

* :mod:`.runner` — the paper's Section VII loop at 100 Hz (trajectory generator -> TPIK solver
  -> simulated servo, closed on the measured state), its log and summary;
* :mod:`.teleop_runner` — the same loop with the teleoperation logic in place of the generator;
* :mod:`.simulate` — the command line ``mgaxos-sim`` (runs the scenarios, writes the results
  with :mod:`mgaxos_trajectory.output`).
"""
