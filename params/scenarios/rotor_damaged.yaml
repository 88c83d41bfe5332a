name: rotor_damaged
description: rotor 4 loses half its thrust at 3 s (a damaged propeller; it keeps turning)
events:
  - {t: 3.0, kind: rotor_failure, rotor: 4, thrust_fraction: 0.5}
