# Part of the evaluation set (see eval-under-pier.yaml): the open-sea square beside the quay in 25 cm / 3 s
# waves from ahead and abeam, two seeds, 60 s each.
scenario: open-sea-square
duration_s: 60
wave_height_m: [0.25]
wave_period_s: [3.0]
wave_heading_deg: [0.0, 90.0]
seed: [1, 9]
