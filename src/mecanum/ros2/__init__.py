"""A DDS bridge to ROS 2 on cyclonedds (the ``[ros]`` extra), without a ROS install.

- :mod:`mecanum.ros2.types`: the ROS 2 message types as cyclonedds IDL structs (their DDS type
  names, e.g. ``geometry_msgs::msg::dds_::Twist_``, and their CDR layout);
- :mod:`mecanum.ros2.nodes`: ``drive`` (the live executor as a node) and ``sim`` (a simulated robot);
- :mod:`mecanum.ros2.params`: the ros2_controllers ``mecanum_drive_controller`` YAML of a robot.

cyclonedds is imported by ``types`` and ``nodes`` only; ``params`` needs nothing but the scenario.
"""
