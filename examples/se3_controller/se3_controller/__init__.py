"""A geometric SE(3) wrench controller for the OMAV graph (controller.py: the law; node.py: the ROS node)."""
