# A real robot: Hiwonder TurboPi-style mecanum chassis (4 motors with encoders), USB camera,
# Hiwonder I2C sonar, Arduino Mega running the rovi firmware on /dev/rovi-mcu (99-rovi.rules).
# Installed as /etc/rovi/rovi.yaml by `make install`; check edits with `rovi check -c FILE`.
camera:
  source: v4l2
  device: /dev/video0          # prefer /dev/v4l/by-id/usb-...-video-index0
  fourcc: MJPG
  width: 640
  height: 480
  fps: 30
  controls:                    # colour thresholds need exposure and white balance locked
    auto_exposure: 1           # 1 = manual
    exposure_dynamic_framerate: 0
    exposure_time_absolute: 156  # 100 us units
    white_balance_automatic: 0
    white_balance_temperature: 4600
    gain: 0
    power_line_frequency: 1    # 50 Hz mains; 2 for 60 Hz

detectors:
  color:
    thresholds: lab.yaml       # rovi's default, keeps grey floors out; hiwonder.yaml is the kit's own table
    colors: [red, green, blue]

behaviours:
  sonar_stop:
    stop_mm: 200
    clear_mm: 260
  color_track:
    color: red
    forward_mps: 0.1
    near_area: 0.2

link:
  port: /dev/rovi-mcu
  link_timeout_ms: 250
  encoder_period_ms: 20
  sonar_period_ms: 50

robot:
  kinematics: mecanum
  wheel_radius_m: 0.0325       # measure yours
  track_width_m: 0.134
  wheel_base_m: 0.096
  ticks_per_rev: 1320          # 11 PPR encoder x 30:1 gearbox x 4 edges
  max_wheel_speed_mps: 0.45
  max_speed_mps: 0.3
  max_omega_rps: 2.0
  motor_map: [0, 1, 2, 3]      # front-left, front-right, rear-left, rear-right
  motor_invert: [false, true, false, true]

pid:
  motor_mode: pwm              # ticks: the MCU's wheel PID holds encoder speed
  wheel: {kp: 0.2, ki: 2.0, kd: 0.0, period_ms: 20}   # the firmware defaults: rovi bench pid
  heading: {kp: 2.5, ki: 0.0, kd: 0.15}

pipeline:
  tick_hz: 20
  stale_s: 0.5

logging:
  level: INFO
  target: auto                 # journald when it runs, else stderr

stats:
  interval_s: 10
