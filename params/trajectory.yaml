# Trajectory publisher, ROS 2 parameter file.
/**:
  ros__parameters:
    trajectory:
      file: a_figure_eight             # name in params/trajectories/ or a path to a waypoint file.
      # A trajectory is refused before the flight if anywhere on it the rigid-body wrench (eq. 4), allocated by
      # the pseudo-inverse (eq. 15), needs a rotor speed above this fraction of vehicle.rotor_speed_max; the rest
      # is the controller's headroom. Measured (docs/runs.md): a 3 m move in 1.4 s needs 0.895 of the
      # limit and is flown with a 0.27 m largest error, in 1.5 s 0.846 and 0.098 m, in 1.6 s 0.804 and 0.038 m; the
      # library trajectories peak at 0.654 (a) to 0.795 (e).
      max_rotor_speed_fraction: 0.85
