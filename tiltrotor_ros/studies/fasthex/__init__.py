"""FAST-Hex (a hexarotor with one synchronised tilt): model.py (dynamics, statics, singularities), ocp.py
(minimum-energy optimal control), sweep.py (the alpha sweep), cli.py (scripts/fasthex.sh). docs/fasthex.md."""
