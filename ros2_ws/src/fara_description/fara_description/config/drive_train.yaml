# FARA-AT2 drive-train data that URDF has no tag for (paper Sec. 6.1).
#
# Gear ratios live only in the URDF <transmission> elements (<mechanicalReduction>); the URDF
# effort limits must equal peak_torque x gear ratio (checked by ftc_core.robot_model.load_robot
# and by the tests); the reflected rotor inertia (armature = ratio^2 x rotor_inertia) is computed
# by the loader and written down nowhere.
#
# Motor values are TYPICAL catalogue values of 200 W / 100 W low-inertia AC servo motors
# (3000 rpm rated, 5000 rpm max, e.g. Panasonic MINAS A5 MSMD 200 W / 100 W, Yaskawa SGMJV /
# Samsung-RS Automation CSM class), not a datasheet of the exact CSMP motors of the robot.
# Units: SI (N m, kg m^2); encoder lines per motor revolution.

motors:
  csmp_200w:          # driven by a CSMP-02BB servo driver (joints 1 and 2)
    rated_power: 200.0        # W
    rated_torque: 0.64        # N m, continuous
    peak_torque: 1.91         # N m, instantaneous (~3 x rated)
    rotor_inertia: 0.14e-4    # kg m^2, without brake
  csmp_100w:          # driven by a CSMP-01BB servo driver (joint 3)
    rated_power: 100.0
    rated_torque: 0.32
    peak_torque: 0.95
    rotor_inertia: 0.05e-4

encoders:
  incremental_2048:   # 2048-line incremental (A/B quadrature) encoder on the motor shaft
    lines: 2048

joints:
  joint_1: {motor: csmp_200w, encoder: incremental_2048}
  joint_2: {motor: csmp_200w, encoder: incremental_2048}
  joint_3: {motor: csmp_100w, encoder: incremental_2048}
