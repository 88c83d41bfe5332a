# The FAST-Hex in the graph (scripts/run.sh --vehicle fasthex loads this file before any --params-file): the
# hexarotor with dual-tilting propellers of the FAST-Hex paper (Morbidi, Bicego, Ryll, Franchi, IROS 2018; README
# "Papers"), its model parameters in params/fasthex/fasthex.yaml (Table I), flown by its regulator
# (core/regulator.py, gains regulator.* in params/controller.yaml). ROS 2 parameter file like params/*.yaml.
/**:
  ros__parameters:
    vehicle:
      type: "fasthex"
      fasthex:
        alpha_deg: 55.0                # deg: the tilt of the paper's closed-loop flight (section IV, Fig. 6a).
        beta_deg: 15.0
    sim:
      # The paper's flight goes from the origin to [4, 6, 8] m (section IV); the floor is at
      # vehicle.fasthex.floor_height (-1 m) and the volume holds the flight with 3 m to spare.
      geofence_min: [-3.0, -3.0, -0.9]
      geofence_max: [7.0, 9.0, 11.0]
