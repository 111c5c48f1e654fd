# Part of the evaluation set for changes to the estimator (with eval-open-sea.yaml and eval-mixed.yaml):
# the under-pier round trip in calm water and in waves from ahead and from 60 deg, two seeds, 80 s each.
# Compare two settings on the same cached bags, ours alone:
#   pierlio bench drift --sweep config/sweeps/eval-under-pier.yaml --out results/a --cache results/cache --estimators ours
#   pierlio bench drift --sweep config/sweeps/eval-under-pier.yaml --out results/b --cache results/cache --estimators ours --config B.yaml
scenario: under-pier
duration_s: 80
wave_height_m: [0.0, 0.3]
wave_period_s: [2.0]
wave_heading_deg: [0.0, 60.0]
seed: [20, 21]
