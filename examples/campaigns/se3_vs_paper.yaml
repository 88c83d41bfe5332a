# The example SE(3) controller (examples/se3_controller) against the OMAV paper's LQRI and PID, on two of
# the paper's trajectories: scripts/campaign.sh examples/campaigns/se3_vs_paper.yaml, with the example's
# package on PYTHONPATH as an absolute path (the missions may run in other directories):
#   PYTHONPATH=$PWD/examples/se3_controller scripts/campaign.sh examples/campaigns/se3_vs_paper.yaml
name: se3_vs_paper
description: a geometric SE(3) wrench controller of the user's against the paper's LQRI and PID
nodes:
  se3: {controller: "python3 -m se3_controller.node"}
matrix:
  trajectories: [a_figure_eight, f_roll_flip]
  controllers: [lqri, pid, se3]
