"""sdfc: the ROS-free core library of the sensorless, low-gain SDFC arm controller.

Units are SI throughout (rad, rad/s, rad/s^2, A, V, N*m, s) unless a name says otherwise
(``_deg``, ``_ms``). Joint-side quantities are the default; motor-side ones say ``motor``.
"""

__version__ = "0.1.0"
