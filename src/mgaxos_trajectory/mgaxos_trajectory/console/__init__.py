"""The operator console's rclpy-free parts: everything the console decides, and its web server.

The console (``console_node``, docs/console.md) is a web page served by the suite on the
command computer: a 3D view of the arm, the TPIK status, jog controls, a goal form, Stop /
Resume and the scenario player. What can be decided without ROS or a web server lives here,
unit-tested on the plain path (tests/test_console.py):

* :mod:`.access` — who may do what: loopback, token, ``Host`` and ``Origin`` checks;
* :mod:`.protocol` — what a page may ask (:func:`~.protocol.parse_request`) and what it is
  sent (status, arm, command targets as JSON);
* :mod:`.logic` — what to do about it: :class:`~.logic.ConsoleLogic` (the jog, its watchdog,
  the rate limits and the teleop / trajectory generator command mux) returns actions;
* :mod:`.settings` — the node's parameters and the page's URL;
* :mod:`.server` — the aiohttp web server (HTTP + websocket) in its own thread;
* :mod:`.browser` — a headless Chromium client for the console's browser test.

The page's own files are in ``src/mgaxos_trajectory/web`` (installed to the package's share
directory; :func:`~.server.find_web_dir`).
"""
