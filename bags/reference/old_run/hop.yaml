name: hop
description: "test fixture: a 0.2 m hop with a 10 deg yaw"
waypoints:
  - {t: 0.0, position: [0.0, 0.0, 1.0], rpy_deg: [0, 0, 0]}
  - {t: 1.5, position: [0.2, 0.0, 1.1], rpy_deg: [0, 0, 10]}
  - {t: 2.0, position: [0.2, 0.0, 1.1]}
