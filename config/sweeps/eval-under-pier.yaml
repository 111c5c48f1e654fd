# Part of the evaluation set for changes to the estimator (eval-*.yaml, 20 bags): the under-pier round trip
# in 15 and 30 cm / 2 s waves from ahead and from 60 deg, two seeds, 80 s each (calm water is in
# eval-under-pier-calm.yaml: with no waves a heading axis would only repeat the same run).
# Compare two settings on the same cached bags, ours alone:
#   pierlio bench drift --sweep config/sweeps/eval-under-pier.yaml --out results/a --cache results/cache --estimators ours
#   pierlio bench drift --sweep config/sweeps/eval-under-pier.yaml --out results/b --cache results/cache --estimators ours --config B.yaml
scenario: under-pier
duration_s: 80
wave_height_m: [0.15, 0.3]
wave_period_s: [2.0]
wave_heading_deg: [0.0, 60.0]
seed: [20, 21]
