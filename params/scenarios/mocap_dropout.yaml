name: mocap_dropout
description: no motion-capture pose for 2 s from 4 s on (the estimator coasts on the IMU)
events:
  - {t: 4.0, kind: mocap_dropout, duration: 2.0}
