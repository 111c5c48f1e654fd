# Part of the evaluation set (see eval-under-pier.yaml): the mixed run (open sea, under the pier, back) in
# 30 cm / 2 s waves, two seeds, at the scenario's own length: GNSS used in open water, rejected under the deck.
#   pierlio bench gnss --sweep config/sweeps/eval-mixed.yaml --out results/a --cache results/cache
scenario: mixed
wave_height_m: [0.3]
wave_period_s: [2.0]
seed: [0, 8]
