# Part of the evaluation set (see eval-under-pier.yaml): the open-sea square in calm water, three seeds, 60 s
# each: the runs along the quay wall where the speed along the wall is barely observed (README, Known
# limits). With Cholesky instead of QR (fusion.smoother.factorization) seeds 1 and 9 here gave no trajectory.
scenario: open-sea-square
duration_s: 60
wave_height_m: [0.0]
seed: [1, 9, 33]
