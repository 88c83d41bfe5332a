"""The OMAV in numpy and scipy (no rclpy), with its per-tick kernels compiled by numba (kernels.py)."""


def compiled_kernels():
    """core/kernels.py, imported on first use: numba, and the kernels' compilation or cache load, come with the
    first allocator, controller or estimator made, not with importing their modules."""
    from tiltrotor_ros.core import kernels
    return kernels


def shaped(shape: tuple, *arrays) -> bool:
    """Whether every one of ``arrays`` has ``shape``: what the compiled kernels need of their inputs (they check
    types themselves, not sizes)."""
    return all(getattr(a, "shape", None) == shape for a in arrays)
