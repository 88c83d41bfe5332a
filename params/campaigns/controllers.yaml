# LQRI against PID on the seven paper trajectories, three seeds each: 42 missions, every one the main job
# (scripts/campaign.sh controllers). About an hour on a 2-core machine, one mission at a time.
name: controllers
description: LQRI and PID on the paper's trajectories (a)-(g), seeds 0-2, nominal conditions.
lists:
  paper: [a_figure_eight, b_figure_eight_80deg, c_fast_figure_eight, d_singular_translation, e_cartwheel,
          f_roll_flip, g_pitch_flip]
matrix:
  trajectories: paper
  controllers: [lqri, pid]
  seeds: {count: 3}
