# The drift-versus-rate sweep of issue 6: the under-pier run in regular waves from 0 to 30 cm, sway
# suppression off (so the boat rolls as much as the waves make it), two seeds, 60 s each.
# Every list is an axis; the bags are all combinations. Keys left out keep the scenario's own value.
# Valid keys: scenario, duration_s, wave_height_m, wave_period_s, wave_heading_deg, spectrum, current_m_s,
# sway_suppression, path_following, seed, cache_dir.
#   pierlio bench drift --sweep config/sweeps/waves.yaml --out results --workers 2
scenario: under-pier
duration_s: 60
wave_height_m: [0.0, 0.1, 0.2, 0.3]
wave_period_s: [2.0]
sway_suppression: [false]
seed: [0, 1]
