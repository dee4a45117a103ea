"""What a simulation run writes (no ROS needed).

* :mod:`.files` — the CSV log, its column list, summary.json and the ROS 2 bag;
* :mod:`.plots` — the figures (PNG, matplotlib Agg);
* :mod:`.report` — ``index.html`` of a results directory, and the tables shared with the
  console output and the docs.
"""
