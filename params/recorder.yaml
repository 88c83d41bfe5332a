# Recorder (MCAP bag of every topic), ROS 2 parameter file.
/**:
  ros__parameters:
    recorder:
      output: ""                       # bag directory; scripts set it per run (-p recorder.output:=DIR).
      discovery_period: 0.1            # s between looks for new topics.
      flush_period: 0.5                # s (wall): the chunk in progress is written out; a killed recorder loses at most this.
      wait_for: ""                     # e.g. "/nuc/odometry,/pixhawk/actuator_command" (scripts/run.sh sets it).
