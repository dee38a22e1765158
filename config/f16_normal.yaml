# The F-16 of f16.yaml with its parameter d ~ normal(0, 0.5) instead of U(-1, 1): an
# unbounded density, whose PC designs grow more conservative with the order
# (docs/numerics.md §5) and which a coverage design answers for a probability
# (docs/coverage.md). Load it after f16.yaml:
#   pc-robust synthesize --params config/f16.yaml --params config/f16_normal.yaml --coverage 0.999
/**:
  ros__parameters:
    model:
      description: 'F-16 at high angle of attack, d ~ normal(0, 0.5)'
      uncertainty:
        densities: ['normal(0, 0.5)']
