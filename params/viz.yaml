# Visualisation (nodes/viz.py: /tf, /tf_static, /viz/vehicle, /viz/path), ROS 2 parameter file.
/**:
  ros__parameters:
    viz:
      rate: 25.0                       # Hz (sim time): /tf and /viz/vehicle; divides the 100 Hz control rate.
      path_rate: 5.0                   # Hz: /viz/path (reference and flown path as line strips).
      path_window: 10.0                # s: the paths' trailing window.
      thrust_scale: 0.02               # m/N: thrust arrow length (hover, ~9 N a rotor: 0.18 m).
