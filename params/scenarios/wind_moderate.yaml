name: wind_moderate
description: 5 m/s mean wind from the west from 1 s on, with Dryden turbulence of MIL-F-8785C's low-altitude model at 1.5 m for that wind (W20 = 5 m/s; sigma_u 1.0 m/s, sigma_w 0.5 m/s), and a 2 m/s 1-cosine gust from the south at 6 s
events:
  - {t: 1.0, kind: wind, mean: [5.0, 0.0, 0.0], turbulence: {altitude: 1.5}}
  - {t: 6.0, kind: gust, amplitude: [0.0, 2.0, 0.0], duration: 1.0}
