# A real UR5 (CB3) over RTDE, with the same structure, camera calibration and limits as the
# simulated default. The camera pose here is the hand-eye calibration result (X_WC); noise and
# hand_eye_error describe the simulation only and are ignored on hardware.
random_seed: 0
structure:
  spec: s06
  position_xy_m: [0.45, 0.0]
camera:
  position_m: [0.50, 0.0, 0.33]
  look_at_m: [0.45, 0.0, 0.01]
gelsight:
  calibration_xyz_m: [0.0, 0.0, 0.0]     # the webcam's mount calibration (docs/hardware.md, step 2)
  calibration_rpy_deg: [0.0, 0.0, 0.0]
arm: !RtdeUr5
  host: 192.168.1.10
  allowed_hosts: [192.168.1.10]    # the driver contacts no other host
  controller: cb3
  frequency_hz: 125.0
  initial_q_rad: [2.24, -1.9, 1.9, -1.57, -1.57, 0.0]
  watchdog_hz: 2.0                 # the controller stops the program if commands pause longer
  streaming:                       # the joint-target stream (hw_ur5_rtde/streaming.py)
    max_tracking_error_rad: 0.1    # the arm this far from every target it could have reached: stop
    hold_error_rad: 0.03           # lagging this far: hold the target, resume re-timed
    servo_lag_s: 0.15              # targets sent this recently count as reachable (servoJ lags)
    stall_gap_s: 0.05              # a longer gap between sends: hold, resume re-timed
    stall_limit_s: 0.4             # no target at all this long: the driver stops the arm
  sensors: real                    # RealSense D435i + GelSight webcam (docs/hardware.md)
  gelsight_device: "0"             # V4L2 index or device path
  gelsight_exposure: 156           # locked exposure, the driver's raw units; null leaves it alone
  realsense_serial: ""             # empty: the first D435i found
motion:
  max_velocity_rad_s: [0.5, 0.5, 0.5, 0.8, 0.8, 0.8]   # slower than simulation for a first run
  max_acceleration_rad_s2: [1.0, 1.0, 1.0, 1.5, 1.5, 1.5]
  max_jerk_rad_s3: [5.0, 5.0, 5.0, 8.0, 8.0, 8.0]
  standoff_m: 0.003               # the guarded press starts this far above the planned surface
  hop_clearance_m: 0.001          # ... or this far above the surface the last touch found
  press_speed_m_s: 0.006
  approach_speed_m_s: 0.05
  retract_speed_m_s: 0.05
  dwell_s: 0.2                    # a CB3: the capture's force is the still dwell's mean
contact_detector:                  # a CB3: as diagrams/sim_cb3.yaml (docs/hardware.md)
  signal: gel                      # the GelSight sees contact, the force estimate confirms it
  gel_contact_fraction: 0.3        # share of the webcam view changed from the reference frame
  gel_hold_s: 0.15                 # longer than one averaged webcam capture (3 frames, 0.1 s)
  gel_press_depth_m: 0.0002        # then this much past where it began (~4.5 N on the gel)
  gel_frame_rate_hz: 125.0         # the webcam port holds its latest frame: read it every tick
  confirm_force_N: 1.0
  filter_samples: 3
  tare_samples: 25                 # a 5-sample tare of the CB3's estimate is off by 1.6 N (σ)
  force_cap_N: 20.0                # CB3 force is estimated from joint currents: keep a low cap
  travel_limit_m: 0.015
  timeout_s: 15.0
  capture_contact_fraction: 0.2    # a capture showing less contact is pressed again (twice)
  max_repress: 2
