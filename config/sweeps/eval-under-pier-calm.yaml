# Part of the evaluation set (see eval-under-pier.yaml): the under-pier round trip in calm water, three seeds.
scenario: under-pier
duration_s: 80
wave_height_m: [0.0]
seed: [20, 21, 22]
