name: servo_stuck
description: the tilt servo of arm 2 sticks at its angle at 3 s
events:
  - {t: 3.0, kind: servo_stuck, arm: 2}
