# The fake FANUC controller and a fake Net F/T with a contact plant: a pushnut entering the hole
# of the still base that examples/fixed_base_recording was recorded from (the simulated fixed
# base, 1 s at 20 Hz, played in a loop). Vision from the recording through the CAD estimator;
# the force from the plant (vfal.drivers.fakes.plant: the fin model of the simulator, the
# gripper's springs and a stiff base plate) at the pose the fake arm is at. Start the fakes
# (they read this file for the tool, the sensor's mounting and ports, and the recording), run:
#   vfal fake-controller --plant examples/cell_plant.yaml &
#   vfal robot --cell examples/cell_plant.yaml --json
#   vfal robot --cell examples/cell_plant.yaml --duration-s 60 --json   # insert, lift, again
# Schema: src/vfal/drivers/cell.py; every field's unit and meaning: docs/hardware.md.
name: fake-crx10ia-l-plant
controller:
  host: 127.0.0.1        # the only host anything is sent to
  port: 60015            # Stream Motion (UDP)
  rmi_port: 16001        # RMI (TCP), used to launch STREAM_MOTN
  use_rmi: true
  command_mode: joint    # joint | cartesian, fixed for the session
  start_move: 3          # 3 commands (24 ms) buffered before motion starts
  limit_margin: 0.95     # use 95 % of the controller's velocity/acceleration/jerk tables
ft:
  source: netft          # the fake Net F/T, reporting the plant's wrench
  host: 127.0.0.1
  port: 49152            # RDT (UDP)
  http_port: 18080       # its calibration (/netftapi2.xml)
  sample_rate_hz: 250.0  # the simulator's F/T rate (paper: 250 Hz, averaged per 8 ms cycle)
  T_tool_sensor: {xyz_m: [0.0, 0.0, -0.075], rpy_deg: [0.0, 0.0, 0.0]}
  sign: 1
tool:
  # The simulator's tool: the nut tip 0.12 m out of the flange (scenario gripper.length_m).
  # The URDF flange frame has x out of the flange; rpy (180, -90, 0) is FANUC's tool frame at
  # the flange (crx10ia_l.yaml), whose +z points out of the flange: the insertion direction.
  T_flange_tool: {xyz_m: [0.12, 0.0, 0.0], rpy_deg: [180.0, -90.0, 0.0]}
safety:
  workspace: {min_m: [0.2, -0.6, 0.05], max_m: [1.1, 0.6, 1.2]}
  tcp_speed_m_s: 0.25
  tcp_acceleration_m_s2: 2.0
  tcp_jerk_m_s3: 50.0
  angular_speed_rad_s: 1.0
  joint_speed_fraction: 0.5
  force:
    max_force_n: 60.0
    max_torque_nm: 5.0
    max_wrench_age_s: 0.05
    retreat_distance_m: 0.02
    retreat_speed_m_s: 0.02
vision:
  source: replay
  recording: fixed_base_recording   # relative to this file; its T_base_hole places the plant
  loop: true                        # a still base: the loop joins without a jump
  model:
    mesh: vfal:base.stl           # the simulated base's 80 boxes as one STL (package data)
    unit_m: 1.0
    T_object_hole: {xyz_m: [0.0, 0.0, 0.0], rpy_deg: [180.0, 0.0, 0.0]}
    spacing_m: 0.002
  rate_hz: 10.0                      # the base stands still: 10 Hz, half the estimator load
