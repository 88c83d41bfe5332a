"""ament_python build of se3_controller (colcon build in a workspace with tiltrotor_msgs, or pip install -e .)."""

from setuptools import setup

package_name = "se3_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="tiltrotor_ros developers",
    maintainer_email="tiltrotor-ros@example.org",
    description="A geometric SE(3) wrench controller for the OMAV graph of tiltrotor_ros.",
    license="BSD-3-Clause",
    entry_points={"console_scripts": ["se3_controller = se3_controller.node:main"]},
)
