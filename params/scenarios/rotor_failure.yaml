name: rotor_failure
description: rotor 1 (upper rotor of arm 1) stops at 3 s; the other eleven carry on
events:
  - {t: 3.0, kind: rotor_failure, rotor: 1}
