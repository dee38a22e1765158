# F-16 at high angle of attack (alpha = 35 deg), from the seed paper, eq. (f16).
# States x = [V, alpha, q, theta, T], inputs u = [delta_e, delta_th].
# The damping terms A[0,2] and A[1,2] are uncertain by +-40%: (1 + 0.4 d), d ~ U[-1, 1].
#
# The model alone, in the wildcard section: every node that loads this file
# (pc_synthesis, mc_synthesis, wc_synthesis, f16_sim, in any namespace) and the
# pc-robust CLI see the same model. The nodes' own settings are in nodes.yaml;
# a model of your own replaces this file and keeps them.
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
