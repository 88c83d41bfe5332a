"""ament_python build of tiltrotor_ros (colcon build in a Jazzy workspace, or pip install -e .)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "tiltrotor_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/params", sorted(glob("params/*.yaml") + glob("params/*.xml"))),
        ("share/" + package_name + "/params/trajectories", sorted(glob("params/trajectories/*.yaml"))),
        ("share/" + package_name + "/params/fasthex", sorted(glob("params/fasthex/*.yaml"))),
        ("share/" + package_name + "/params/scenarios", sorted(glob("params/scenarios/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tiltrotor_ros developers",
    maintainer_email="tiltrotor-ros@example.org",
    description="ROS 2 Jazzy simulation of the ETH Zurich OMAV tiltrotor and its analyses.",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "plant = tiltrotor_ros.nodes.plant:main",
            "estimator = tiltrotor_ros.nodes.estimator:main",
            "controller = tiltrotor_ros.nodes.controller:main",
            "regulator = tiltrotor_ros.nodes.regulator:main",
            "allocator = tiltrotor_ros.nodes.allocator:main",
            "recorder = tiltrotor_ros.nodes.recorder:main",
            "trajectory = tiltrotor_ros.nodes.trajectory:main",
            "echo_commander = tiltrotor_ros.stand_ins.echo_commander:main",
            "viz = tiltrotor_ros.nodes.viz:main",
            "vehicle_report = tiltrotor_ros.tools.vehicle_report:main",
            # the command-line tools (scripts/*.sh run the same main()s)
            "mission = tiltrotor_ros.tools.mission:main",
            "check_node = tiltrotor_ros.tools.check_node:main",
            "replay = tiltrotor_ros.tools.replay:main",
            "bag = tiltrotor_ros.tools.bag_tool:main",
            "experiments = tiltrotor_ros.tools.experiments:main",
            "energy = tiltrotor_ros.tools.energy_flights:main",
            "fidelity = tiltrotor_ros.tools.fidelity:main",
            "estimator_accuracy = tiltrotor_ros.tools.estimator_accuracy:main",
            "morphology = tiltrotor_ros.studies.morphology.cli:main",
            "fasthex = tiltrotor_ros.studies.fasthex.cli:main",
            "bench_plant = tiltrotor_ros.tools.bench_plant:main",
            "bench_control = tiltrotor_ros.tools.bench_control:main",
            "bench_graph = tiltrotor_ros.tools.bench_graph:main",
            "bench_jitter = tiltrotor_ros.tools.bench_jitter:main",
            "hover = tiltrotor_ros.tools.hover:main",
            "step_response = tiltrotor_ros.tools.step_response:main",
            "link = tiltrotor_ros.tools.link:main",
            "campaign = tiltrotor_ros.tools.campaign:main",
            "cluster_costs = tiltrotor_ros.tools.cluster_costs:main",
        ],
    },
)
