# A real cell: FANUC CRX-10iA/L on an R-30iB Mini Plus, ATI Net F/T at the wrist, Intel
# RealSense D435 fixed beside the base (eye-to-hand), the base's CAD mesh for the estimator.
# Addresses are placeholders for a 192.168.1.0/24 cell network: set them to yours. Check every
# address before any motion, then run:
#   vfal robot --cell examples/cell_crx.yaml --dry-run --json
#   vfal robot --cell examples/cell_crx.yaml --seconds 60 --json
# Schema: src/vfal/drivers/cell.py; every field's unit, range and default: docs/hardware.md.
name: crx10ia-l-cell
controller:
  host: 192.168.1.10     # the controller's IP (a literal; no name lookups)
  port: 60015            # Stream Motion UDP port (FANUC's fixed 60015)
  rmi_port: 16001        # RMI TCP port (FANUC's fixed 16001; option R912)
  use_rmi: true          # launch the STREAM_MOTN TP program over RMI (else start it on the pendant)
  command_mode: joint    # joint | cartesian, fixed for the session
  start_move: 9          # commands buffered before motion [1, 9], 8 ms each: 9 holds on a loaded host
  limit_margin: 0.95     # fraction of the controller's velocity/acceleration/jerk tables used
  reply_timeout_s: 0.5   # wait for a query's reply and the first status after start [s]
  # Cartesian mode only: the robot base in the active user frame, the UTOOL in the tool frame.
  T_userframe_base: {xyz_m: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
  T_tool_utool: {xyz_m: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
ft:
  source: netft          # stream_motion (status 204) | netft (ATI RDT) | none
  host: 192.168.1.20     # the Net F/T's IP
  port: 49152            # RDT UDP port (ATI's fixed 49152)
  http_port: 80          # its web server: /netftapi2.xml, the active calibration
  read_calibration: true # counts per N and N m read from the sensor at start
  sample_rate_hz: 1000.0 # RDT output rate, as set on the sensor's web page [Hz]
  # Sensor frame in the tool frame: the sensor sits 0.15 m behind the TCP on the tool axis.
  T_tool_sensor: {xyz_m: [0.0, 0.0, -0.15], rpy_deg: [0.0, 0.0, 0.0]}
  sign: 1                # +1: the sensor reports the environment's push on the tool
  zero_window: 25        # samples averaged when the sensor is zeroed at the start pose
tool:
  # Tool centre point (tip of the held nut, +z = insertion) 0.20 m out of the URDF flange
  # frame, whose x is out of the flange; rpy (180, -90, 0) is FANUC's tool frame at the flange.
  T_flange_tool: {xyz_m: [0.20, 0.0, 0.0], rpy_deg: [180.0, -90.0, 0.0]}
safety:
  workspace: {min_m: [0.2, -0.6, 0.05], max_m: [1.1, 0.6, 1.2]}  # TCP box, base frame [m]
  tcp_speed_m_s: 0.25            # TCP speed limit [m/s] (ISO/TS 15066 collaborative range)
  tcp_acceleration_m_s2: 2.0     # [m/s^2]
  tcp_jerk_m_s3: 50.0            # [m/s^3]
  angular_speed_rad_s: 1.0       # tool angular speed limit [rad/s]
  joint_speed_fraction: 0.5      # of each joint's rated speed
  force:
    max_force_n: 60.0            # force abort [N]
    max_torque_nm: 5.0           # torque abort [N m]
    max_wrench_age_s: 0.05       # newest F/T sample older than this stops the task [s]
    retreat_distance_m: 0.02     # retreat along -z after a force abort [m]
    retreat_speed_m_s: 0.02      # [m/s]
vision:
  source: realsense              # synthetic | replay | realsense | external
  # The camera's optical frame in the base frame: paste the line `vfal calibrate --from DIR
  # --out T_base_camera.yaml` writes (docs/perception.md). This placeholder is not a calibration.
  T_base_camera: {xyz_m: [0.6, -0.55, 0.45], rpy_deg: [-120.0, 0.0, 0.0]}
  rate_hz: 20.0                  # estimates per second (paper: 20), at most camera.fps
  # latency_s unset: the estimator's measured compute time is given to the controller
  camera:
    serial: null                 # the D4xx's serial number; null: the only one connected
    width_px: 640
    height_px: 480
    fps: 30                      # 6 | 15 | 30 | 60
    wait_timeout_ms: 1000        # longest wait for a frame set [ms]
    max_frame_age_s: 0.2         # older frames are refused [s]
  model:
    mesh: vfal:base.stl          # STL, OBJ or PLY; relative to this file, or vfal:NAME
    unit_m: 1.0                  # metres per file unit (0.001 for a CAD export in mm)
    T_object_hole: {xyz_m: [0.0, 0.0, 0.0], rpy_deg: [180.0, 0.0, 0.0]}  # hole on the object
    spacing_m: 0.002             # surface sample spacing [m]
runtime:
  max_late_s: 0.024              # a cycle later than this stops the task [s] (3 cycles)
  max_state_age_s: 0.048         # newest robot status older than this stops the task [s]
  brake_timeout_s: 2.0           # longest deceleration before the loop ends anyway [s]
  check_timeout_s: 1.0           # --dry-run: longest wait of each service check [s]
  gc: idle                       # cyclic GC only in a cycle's idle time (auto: CPython's own)
  priority: fifo                 # SCHED_FIFO for the session's threads (nice | normal); refused: noted
  fifo_priority: 50              # SCHED_FIFO priority [1, 99]
  nice: -10                      # nice value [-20, 19] (priority nice, or fifo refused)
  streaming: thread              # Stream Motion client in this process (process: a child, shared memory)

task:
  method: vfal                   # the controller's method (vfal_plus: this project's; docs/control.md)
  insert_timeout_s: 15.0         # an attempt in contact this long without completing: lift, retry [s] (null: none)
  max_retries: 3                 # failed attempts (jam, time-out, no contact) before the task fails
