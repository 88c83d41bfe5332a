"""Tilt-rotor morphology: model.py (force/torque spaces of a design and their metrics), optimize.py (design
optimisation), cli.py (scripts/morphology.sh). docs/morphology.md."""
