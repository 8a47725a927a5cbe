# sim_node with the thesis's platform (Table 4.2); every value here is the node's default.
# The vehicle geometry names are those of mecanum_kinematics' params files, so
# `--params-file .../mecanum_kinematics/config/thesis_platform.yaml` works for both nodes.
/**:
  ros__parameters:
    model: suggested            # suggested | suggested_kkt | approximation | approximation_rotated
    physics_rate: 1000.0        # Hz, RK4 steps per simulated second
    control_rate: 100.0         # Hz, speed PID (10 ms, Nexus board)
    publish_rate: 50.0          # Hz of simulated time
    real_time_factor: 1.0       # 0: as fast as possible
    wheel_radius: 0.05          # R, m
    half_track: 0.18            # l, m
    rho_front: 0.2              # rho2, m: centre of mass to the FRONT axle
    rho_rear: 0.2               # rho1, m: centre of mass to the REAR axle
    roller_angles: [0.7853981633974483, 0.7853981633974483, 0.7853981633974483, 0.7853981633974483]
    m0: 20.0                    # chassis mass, kg
    m1: 0.3                     # one wheel, kg
    max_wheel_torque: 0.9       # N m, motor driver current limit
    initial_x: 0.0
    initial_y: 0.0
    initial_yaw: 0.0
    cmd_timeout: 0.5            # s without a valid command: speed targets zero
    max_command_speed: 50.0     # rad/s, larger wheel_commands are rejected
    max_command_effort: 5.0     # N m, larger wheel_efforts are rejected
    pid_kp: 0.024669016         # duty per rad/s  (vendor Kc 0.31 over the 120 rpm span)
    pid_ki: 2.4669016           # duty per rad    (vendor TauI 0.01 s)
    pid_kd: 0.0                 # duty s per rad  (vendor TauD 0)
    encoder_counts_per_rev: 768 # 12 CPR x 64:1; 0: exact angles
    odom_frame_id: odom
    base_frame_id: base_link
    publish_tf: true
    publish_clock: true      # false for all but one of several simulated vehicles
    path_length: 2000
    # calibration (what mecanum_identify writes); the commented values are the defaults
    payload_mass: 0.0           # kg, a rider; payload_* change at run time (state kept)
    payload_x: 0.0              # m, payload centre in base_link
    payload_y: 0.0
    payload_yaw_inertia: 0.0    # kg m^2 about the payload's own centre
    # mass: 21.2                # kg without payload; default m0 + 4 m1
    # com_x: 0.0                # m, centre of mass in base_link without payload
    # com_y: 0.0
    # yaw_inertia: 0.5703       # kg m^2 about the centre of mass; default from m0, m1, geometry
    # wheel_inertia: 0.000375   # kg m^2, J1 = m1 R^2 / 2
    viscous_friction: [0.0]     # N m s/rad, 1 value or 4 (FL FR RL RR)
    dry_friction: [0.0]         # N m, 1 value or 4
    # motor_stall_torque: 3.6   # N m, G_u: moment at full duty and standstill (rated motor)
    # motor_damping: 0.2865     # N m s/rad, G_e: back-EMF damping at the wheel (rated motor)
    slope_angle: 0.0            # deg, 0..30
    slope_direction: 0.0        # rad in odom: the direction in which the ground rises
    max_command_duty: 1.0       # wheel_duty beyond this is rejected
