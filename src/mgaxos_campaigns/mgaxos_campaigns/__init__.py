"""The proving ground of MGAXOS: reliability and safety campaigns, the cycle profile, and the
rigs and harnesses that drive the real nodes (issues 6, 11, 12, 27).

Nothing of the product (mgaxos_kinematics, mgaxos_servo_sim, mgaxos_trajectory) imports this
package; it imports them. As in the other packages, the modules at the top are plain Python
(no rclpy, tested in tests/ without ROS) and ``ros/`` holds everything that imports rclpy or a
message package, the command lines that drive a rig included.

**Library campaign** (``mgaxos-campaign``, or ``python -m mgaxos_campaigns.library``;
no ROS needed). Deterministic given ``--seed``: 10,000 random straight-line and circular handle
trajectories through the embedded runner (trajectory -> TPIK -> servo simulator), a simulated
hour of random commands in one long-lived loop, 5,000 generator-fuzzing cases and 500
wearer-driven cases, a simulated wearer moving the arm in wearer mode through a lagging servo
(``--quick``: 400, 300 s, 1,000, 60). Every control step is checked for non-finite or
over-limit joint velocities, commands past the safe stops, positions past the hard stops, armed
manipulability indices below 0.98 of their bound, refused valid and accepted invalid commands,
exceptions, and (long run) drift of held tasks; it also measures RSS and the step time.
Writes ``campaign.json`` and ``campaign.md``.

* :mod:`.common` -- shared constants (control period, bound sets, families, violation kinds),
  the campaign's model and random draws;
* :mod:`.circle` -- :class:`~.circle.CircularMove`, the campaign's circle primitive;
* :mod:`.monitor` -- :class:`~.monitor.SafetyMonitor` and the definitions of the violations;
* :mod:`.cases` -- case generation (:func:`~.cases.make_case`);
* :mod:`.trajectories` -- running, checking and aggregating the cases;
* :mod:`.wearer_cases` -- the wearer-driven cases (:func:`~.wearer_cases.make_wearer_case`);
* :mod:`.wearer_trajectories` -- running, checking and aggregating them;
* :mod:`.long_run` -- the long run (:func:`~.long_run.run_long`);
* :mod:`.fuzz` -- generator fuzzing (:func:`~.fuzz.fuzz_generator`);
* :mod:`.report` -- ``campaign.json`` and ``campaign.md``;
* :mod:`.library` -- the command line (``main``, ``--replay``, ``--wearer-replay``).

**Node campaign** (``python3 -m mgaxos_campaigns.ros.node_campaign --out DIR``, under ROS 2
Jazzy after ``colcon build``): starts the installed ``tpik``, ``servo_sim`` and
``trajectory_generator`` nodes on loopback DDS, and measures the achieved control rate and the
command-in -> velocity-out latency at 100 Hz and 1 kHz, the ``tpik/stop`` service during motion,
a ~1 kHz stream of hostile task commands, bad parameter requests, SIGKILL of the servo and of
the generator, SIGTERM/SIGKILL of tpik and out-of-order stamps. Writes ``node_campaign.json``
and ``node_campaign.md``.

* :mod:`.node_measure` -- statistics, rates and latency matching (no ROS);
* :mod:`.node_cases` -- task commands, hostile commands, bad parameter requests (no ROS);
* :mod:`.node_processes` -- the node processes it starts and the loopback DDS environment;
* :mod:`.node_phases` -- the campaign's state and its timed phases (rate, latency, stop);
* :mod:`.node_faults` -- the fault phases (hostile stream, parameters, kills, probes);
* :mod:`.node_report` -- the report;
* :mod:`.ros.node_campaign` -- the command line and the order of the phases;
* :mod:`.ros.campaign_rig` -- the campaign's rclpy node.

**Cycle profile** (``python3 -m mgaxos_campaigns.ros.cycle_profile``, under ROS 2): where the
tpik node's 1 kHz cycle spends its time. :mod:`.cycle_parts` -- its timers, deadline loop and
report (no ROS); :mod:`.ros.cycle_profile` -- the command line; :mod:`.ros.cycle_rig` -- its
rclpy side.

**Harnesses** of the launch tests in ``src/mgaxos_campaigns/test/``, also run by hand:
:mod:`.ros.two_hosts` (the two-host test's probe) and :mod:`.ros.shutdown_loop` (start, flood,
signal every node; ``python3 -m mgaxos_campaigns.ros.shutdown_loop``).
"""
