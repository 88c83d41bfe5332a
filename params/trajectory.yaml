# Trajectory publisher, ROS 2 parameter file.
/**:
  ros__parameters:
    trajectory:
      file: a_figure_eight             # name in params/trajectories/ or a path to a waypoint file.
