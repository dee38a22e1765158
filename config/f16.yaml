# F-16 at high angle of attack (alpha = 35 deg), from the seed paper, eq. (f16).
# States x = [V, alpha, q, theta, T], inputs u = [delta_e, delta_th].
# The damping terms A[0,2] and A[1,2] are uncertain by +-40%: (1 + 0.4 d), d ~ U[-1, 1].
#
# The model sits in the wildcard section, so every node that loads this file
# (pc_synthesis, mc_synthesis, wc_synthesis, f16_sim) and the pc-robust CLI see
# the same model. Each node's own settings follow under its name.
/**:
  ros__parameters:
    model:
      description: 'F-16 at high angle of attack (Bhattacharya, eq. f16)'
      states: [V, alpha, q, theta, T]
      inputs: [delta_e, delta_th]
      uncertainty:
        names: [d]
        densities: ['uniform(-1, 1)']
      A: ['0.1658', '-13.1013', '-7.2748*(1 + 0.4*d)', '-32.1739', '0.2780',
          '0.0018', '-0.1301',  '0.9276*(1 + 0.4*d)',   '0',        '-0.0012',
          '0',      '-0.6436',  '-0.4763',              '0',        '0',
          '0',      '0',        '1',                    '0',        '0',
          '0',      '0',        '0',                    '0',        '-1']
      B: [0.0,   -0.0706,
          0.0,   -0.0004,
          0.0,   -0.0157,
          0.0,    0.0,
          64.94,  0.0]
      Q: [1.0e-1, 0.0,   0.0,    0.0, 0.0,
          0.0,    1.0e2, 0.0,    0.0, 0.0,
          0.0,    0.0,   1.0e-2, 0.0, 0.0,
          0.0,    0.0,   0.0,    1.0, 0.0,
          0.0,    0.0,   0.0,    0.0, 1.0e-3]
      R: [1.0e2, 0.0,
          0.0,   5.0e-3]

# Polynomial-chaos design (Theorem 3), order 5.
pc_synthesis:
  ros__parameters:
    method: pc
    order: 5

# Monte-Carlo benchmark design: the same LMI at 200 sampled plants.
mc_synthesis:
  ros__parameters:
    method: mc
    samples: 200
    seed: 0

# Worst-case (vertex) design: the LMI at d = -1 and d = +1, which holds on the
# whole support box; PC and MC converge to it as their nodes reach the ends.
wc_synthesis:
  ros__parameters:
    method: worst_case

# Sample-plant simulator: every gain above is run on the same 1000 plants drawn
# from the model's density, from random initial states x0 ~ N(0, I), so that the
# mean cost estimates E[tr P_Δ(K)] (the bound Theorem 3 minimises through tr P).
f16_sim:
  ros__parameters:
    gain_topics: ['/pc_synthesis/gain', '/mc_synthesis/gain', '/wc_synthesis/gain']
    samples: 1000
    seed: 0
    x0_mode: random
    dt: 0.05
    duration: 30.0
    real_time_factor: 0.0
    log_dir: runs
