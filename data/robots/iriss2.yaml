# IRISS-class intraocular robot (the reference paper's second-generation system): two
# identical five-joint arms, each a spherical parallel mechanism with a remote centre of
# motion (RCM), mounted on its own XYZ stage.
#
# Every quantity carries its unit in its value; the loader rejects missing units, wrong
# dimensions, unknown fields and missing fields, naming file, line and field.
#
# Sources: the paper's joint-limit table, motor resolution table, bandwidth table and text
# (lead screw, load, speed, precision, stage). Where the paper gives no number (speed,
# acceleration and jerk limits of the rotary joints, the arms' placement) the value is an
# operating limit or an installation layout of ours, and says so.

name: iriss2
control_rate: 1000 Hz            # drives run at 1 kHz over EtherCAT
bus_latency_max: 1 ms            # "latency less than 1 ms"
tip_incremental_resolution: 1 um # incremental motion resolution at the tool tip
backlash_at_link: 1 um           # measured at the outer link (gauging probe)
backlash_at_tip: 0.2 um          # the same backlash, seen at the tool tip

# Nominal geometry of the spherical mechanism. Base frame B sits at the RCM with z_B along
# the tool axis at theta1 = theta2 = 0. Joint 1 turns about -z_B; joint 2's axis is this
# angle from joint 1's axis, and the tool axis is the same angle from joint 2's axis (so the
# tool lies on joint 1's axis at theta2 = 0). The DH optimisation found 60 deg for both.
spherical_mechanism:
  link_angle: 60 deg

joints:
  theta1:
    kind: revolute
    min: -70 deg
    max: 0 deg
    actuator: Harmonic Drive FHA-11C
    encoder_counts_per_rev: 8000
    gear_ratio: 100
    # The printed resolution. 8000 counts/rev through 100:1 would be 0.00045 deg/count; the
    # paper's table does not follow from its own columns, so its printed value is used.
    resolution: 0.0054 deg/count
    bandwidth: 37.5 Hz           # the bandwidth table's first row (misprinted as theta2)
    max_speed: 30 deg/s          # operating limit (not in the paper)
    max_acceleration: 300 deg/s^2   # operating limit (not in the paper)
    max_jerk: 6000 deg/s^3       # operating limit (not in the paper)
  theta2:
    kind: revolute
    min: -40 deg
    max: 40 deg
    actuator: Harmonic Drive FHA-8C
    encoder_counts_per_rev: 8000
    gear_ratio: 100
    resolution: 0.0054 deg/count # printed (see theta1)
    bandwidth: 18 Hz
    max_speed: 30 deg/s          # operating limit (not in the paper)
    max_acceleration: 300 deg/s^2   # operating limit (not in the paper)
    max_jerk: 6000 deg/s^3       # operating limit (not in the paper)
  d3:
    kind: prismatic              # insertion along the tool axis, through the RCM
    min: -40 mm                  # negative: tool withdrawn behind the RCM
    max: 25 mm
    actuator: Maxon DCX10L with a miniature lead screw; RLS RLC2HD linear sensor on the rail
    encoder_counts_per_rev: 1024
    gear_ratio: 16
    # The printed resolution (that of the position measured on the rail). 1.219 mm per turn
    # over 1024 x 16 counts would be 0.0744 um/count at the motor encoder.
    resolution: 0.255 um/count
    lead: 1.219 mm/rev
    load: 0.9 kg
    bandwidth: 13 Hz
    max_speed: 15.36 mm/s        # the paper's maximum allowable linear speed
    max_acceleration: 150 mm/s^2 # operating limit (not in the paper)
    max_jerk: 3000 mm/s^3        # operating limit (not in the paper)
  theta4:
    kind: revolute               # tool roll about its own axis
    min: -720 deg
    max: 720 deg
    actuator: Maxon DCX6M, capstan transmission
    encoder_counts_per_rev: 256
    gear_ratio: 15
    resolution: 0.023 deg/count  # printed (256 x 15 counts/rev would be 0.094 deg/count)
    max_speed: 180 deg/s         # operating limit (not in the paper)
    max_acceleration: 1800 deg/s^2  # operating limit (not in the paper)
    max_jerk: 36000 deg/s^3      # operating limit (not in the paper)

# Joint 5 drives the tool's own function (grasp, inject) through a lead screw in the tool.
# Its range is a property of each tool (data/tools/): the paper's "0 to 500 mm" cannot be a
# stroke inside an eye and is taken as a misprint.
tool_drive:
  actuator: Maxon DCX6M, lead screw in the tool
  encoder_counts_per_rev: 256
  gear_ratio: 15
  resolution: 0.023 deg/count    # printed, at the drive's output shaft

arms:
  # base_in_world is X_WB at stage home: where this arm's nominal RCM and base axes sit in
  # the operating-table frame W. Installation-specific; this is an example layout with the
  # two incisions 12 mm apart and the tools pointing down into the eye, 30 deg from vertical.
  - name: left
    base_in_world:
      translation: [-6 mm, 0 mm, 0 mm]
      rotation_zyx: [0 deg, 0 deg, 150 deg]
    stage:                       # Optic Focus MOXYZ-02-100-100-100
      travel: [100 mm, 100 mm, 100 mm]
      home: [50 mm, 50 mm, 50 mm]
      precision: 1 um
      accuracy: 5 um
      rotation_zyx_in_world: [0 deg, 0 deg, 0 deg]   # stage axes S in W
  - name: right
    base_in_world:
      translation: [6 mm, 0 mm, 0 mm]
      rotation_zyx: [180 deg, 0 deg, 150 deg]
    stage:
      travel: [100 mm, 100 mm, 100 mm]
      home: [50 mm, 50 mm, 50 mm]
      precision: 1 um
      accuracy: 5 um
      rotation_zyx_in_world: [0 deg, 0 deg, 0 deg]
