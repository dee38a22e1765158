# The settings of the package's nodes, for any model: the launch files and the demo
# load the model file first and this file after it.
#
# Keys are rcl wildcard node keys: /**/mc_synthesis is a node named mc_synthesis in
# any namespace, so `-r __ns:=/robot1` keeps each node's settings. These sections
# outrank `-p` overrides and the /** entries of launch files (ROS precedence), so
# settings a user will override at start-up (log_dir, real_time_factor,
# synthesize_on_start) are left out: set them with `-p`, a launch argument, or a
# second parameter file.

# Polynomial-chaos design (Theorem 3), order 5.
/**/pc_synthesis:
  ros__parameters:
    method: pc
    order: 5

# Monte-Carlo benchmark design: the same LMI at 200 sampled plants.
/**/mc_synthesis:
  ros__parameters:
    method: mc
    samples: 200
    seed: 0

# Worst-case (vertex) design: the LMI at the vertices of the support box, which
# holds on the whole box; PC and MC converge to it as their nodes reach the ends.
/**/wc_synthesis:
  ros__parameters:
    method: worst_case

# Discrete-time PC design for a controller that samples every 0.4 s (2.5 Hz) and
# holds u = K x_k: the plant is discretised by zero-order hold. The continuous PC
# gain, sampled as slowly, destabilises every plant (f16_sim_zoh shows it).
/**/pcd_synthesis:
  ros__parameters:
    method: pc
    order: 5
    sample_time: 0.4

# Sample-plant simulator: every gain above is run on the same 1000 plants drawn
# from the model's density, from random initial states x0 ~ N(0, I), so that the
# mean cost estimates E[tr P_Δ(K)] (the bound Theorem 3 minimises through tr P).
# The gain topics are relative: in namespace /robot1 they are /robot1/pc_synthesis/gain, ...
/**/f16_sim:
  ros__parameters:
    gain_topics: ['pc_synthesis/gain', 'mc_synthesis/gain', 'wc_synthesis/gain']
    samples: 1000
    seed: 0
    x0_mode: random
    dt: 0.05
    duration: 30.0

# The same plants under sampled control at 0.4 s: the discrete design at its own
# sample time, and the continuous PC gain held over the same period.
/**/f16_sim_zoh:
  ros__parameters:
    gain_topics: ['pc_synthesis/gain', 'pcd_synthesis/gain']
    samples: 1000
    seed: 0
    x0_mode: random
    dt: 0.05
    duration: 30.0
    controller_sample_time: 0.4
