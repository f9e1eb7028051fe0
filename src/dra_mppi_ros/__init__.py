"""DRA-MPPI: Dynamic Risk-Aware Model Predictive Path Integral control for crowd navigation.

Core packages (no rospy import): ``dynamics``, ``sampling``, ``risk``, ``planning``, ``prediction``,
``tracking``, ``simulation``, ``evaluation``, ``configuration``. ROS nodes live in ``ros``.
"""

__version__ = "0.1.0"
