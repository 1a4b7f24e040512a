# The default simulated inspection: a UR5 with a wrist F/T sensor (an e-Series flange sensor, or
# an external one) and a GelSight, on a table with structure s06 (real and painted fake cracks),
# a RealSense-D435i-like camera above it. Contact is detected by force. A CB3, which estimates its
# TCP force from joint currents, is diagrams/sim_cb3.yaml. Units: metres, radians unless a key
# says otherwise. Every noise default is taken from the real hardware (see drake_crack/scenario.py).
random_seed: 0
plant_config:
  time_step: 0.008                 # s; the control period (drake_crack/scenario.py)
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: sap
structure:
  spec: s06                      # a default name (s01..s10) or a path to a spec YAML
  position_xy_m: [0.45, 0.0]
  yaw_deg: 0.0
table:
  size_m: [1.2, 0.9, 0.04]
  center_xy_m: [0.3, 0.0]
camera:
  position_m: [0.50, 0.0, 0.33]
  look_at_m: [0.45, 0.0, 0.01]
  image_up_W: [0.0, 1.0, 0.0]
  width: 1280
  height: 720
  focal_x_px: 920.0
  focal_y_px: 920.0
  center_x_px: 639.5
  center_y_px: 359.5
  color_sigma: 2.0                 # colour noise, 8-bit levels
  depth_model: !Stereo {}          # D435 active IR stereo (drake_crack/station/stereo_depth.py);
                                   # !Gaussian {} is a perfect depth render plus noise
  hand_eye_error:
    translation_m: 0.001
    rotation_deg: 0.3
gelsight:
  mount_error:                     # true sensor pose on the flange vs the CAD pose believed
    translation_m: 0.0001
    rotation_deg: 0.1
arm: !SimUr5
  initial_q_rad: [2.24, -1.9, 1.9, -1.57, -1.57, 0.0]
  control_period_s: 0.008          # CB3 servo rate, 125 Hz
  repeatability_m: 0.0001          # UR5: +-0.1 mm
  wrench_noise:
    preset: ft_sensor              # e-Series flange F/T, sigma 0.5 N (a CB3: diagrams/sim_cb3.yaml)
planner:
  spacing_fraction: 0.8            # paper: d = 4/5 of the GelSight view length
  spur_prune_mm: 2.0
  depth_inlier_mm: 2.0             # depth this far off a window's plane is another surface
  join_gap_mm: 4.0                 # fragments whose ends are this close ...
  join_angle_deg: 30.0             # ... and point at each other are one crack
  join_offset_mm: 1.5              # ... or pass this close by each other's end
  wide_wall_margin_mm: 2.7         # a wide crack's views hold its walls moved this far (hand-eye)
  depth_gaps: true                 # plan on the open gaps the depth sees as well as the mask
  depth_gap_mm: 3.0                # ... depth this far below the top face's plane
  depth_gap_min_width_mm: 2.5      # ... at least this wide (narrower: the stereo's specks)
  depth_gap_edge_band_mm: 6.0      # ... and this far inside the outline (the stereo's shadow)
motion:
  max_velocity_rad_s: [1.0, 1.0, 1.0, 1.5, 1.5, 1.5]
  max_acceleration_rad_s2: [2.0, 2.0, 2.0, 3.0, 3.0, 3.0]
  max_jerk_rad_s3: [10.0, 10.0, 10.0, 15.0, 15.0, 15.0]
  standoff_m: 0.003               # the guarded press starts this far above the planned surface
  hop_clearance_m: 0.001          # ... or this far above the surface the last touch found
  press_speed_m_s: 0.006
  approach_speed_m_s: 0.05
  retract_speed_m_s: 0.05
  dwell_s: 0.1
contact_detector:
  signal: force                    # the press ends at the wrist sensor's threshold
  threshold_N: 5.0
  force_cap_N: 25.0
  travel_limit_m: 0.015
  timeout_s: 15.0
cracks:
  exposure: humidity               # the tolerable width cracks.json compares with (ACI 224R-01)
