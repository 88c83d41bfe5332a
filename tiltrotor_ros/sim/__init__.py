"""The world side: the plants (the OMAV's sim/plant.py, the FAST-Hex's sim/fasthex.py) with their models, failsafe,
scenarios and wind, and the no-ROS loop."""


def make_plant(params, *, seed: int | None = None):
    """The plant of ``params``' vehicle.type: the OMAV's (sim/plant.py Plant) or the FAST-Hex's (sim/fasthex.py)."""
    if params["vehicle.type"] == "fasthex":
        from tiltrotor_ros.sim.fasthex import FastHexPlant

        return FastHexPlant.from_params(params, seed=seed)
    from tiltrotor_ros.sim.plant import Plant

    return Plant.from_params(params, seed=seed)
