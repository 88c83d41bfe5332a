"""The two paper studies beside the OMAV flight stack: FAST-Hex minimum-energy trajectories (fasthex/) and
the tilt-rotor morphology analysis (morphology/). Each has its model, optimisation, plots and command line;
they share only the vehicle geometry helpers of core/vehicle.py with the flight stack."""
