# The reference boat (i-Boat2 class): 1.2 m x 0.8 m x 0.64 m, 53 kg, four T200 in an "X", two hulls.
# Every key is required and checked; an unknown key is an error.
hull:
  length_m: 1.2
  beam_m: 0.8
  height_m: 0.64
  mass_kg: 53.0
  draft_m: 0.11            # 53 kg on two 1.2 m x 0.2 m hulls
  hull_width_m: 0.2
  hull_offset_m: 0.3
  inertia_kg_m2: [4.6, 8.2, 9.2]   # solid-box estimates m(b^2+h^2)/12, m(l^2+h^2)/12, m(l^2+b^2)/12
  cg_above_waterline_m: 0.1
hydro:
  added_mass_surge_kg: 5.3        # ~0.1 m
  added_mass_sway_kg: 79.5        # ~1.5 m
  added_inertia_yaw_kg_m2: 15.6   # ~1.7 Izz
  added_inertia_roll_kg_m2: 0.5
  added_inertia_pitch_kg_m2: 0.8
  damping_linear: [8.0, 30.0, 6.0]
  damping_quadratic: [25.0, 180.0, 10.0]
seakeeping:
  natural_period_s: [1.0, 0.9, 0.9]   # heave, roll, pitch
  damping_ratio: [0.3, 0.2, 0.4]
  water_density_kg_m3: 1000.0          # fresh water in the pool; 1025 at sea
thrusters:
  r1x_m: 0.4
  r1y_m: 0.3
  r2x_m: 0.4
  r2y_m: 0.3
  depth_below_cg_m: 0.2
  voltage_v: 16.0
  lag_s: 0.1
controller:
  K_P: 60.0
  K_D: 80.0
  K_I: 20.0
  K_theta: 40.0
  K_theta_d: 15.0
  K_p: 60.0
  K_r: 60.0
  K_y: 10.0
  circle_radius_m: 0.6
  reach_radius_m: 0.15
  max_force_n: 60.0
  integral_limit_m_s: 1.0
  use_null_space: true
  control_rate_hz: 50.0
  observer:                        # disturbance observer while path following (docs/path-following.md)
    gain: 1.0                      # share of the estimated external force cancelled; 0: the paper's law
    cutoff_hz: 4.0                 # passes the wave period (2 s: 7 deg lag), below velocity-difference noise
    mean_cutoff_hz: 0.05           # the steady push (a helpful one along the path is not cancelled)
    mass_kg: [58.3, 132.5]         # the controller's model of the boat: rigid body + added mass (surge, sway)
    damping_linear: [8.0, 30.0]
    damping_quadratic: [25.0, 180.0]
    thrust_lag_s: 0.1
    lead_thrust_lag: true          # cancel the 0.1 s lag, so the cancelling thrust arrives in phase
    max_force_n: 80.0
