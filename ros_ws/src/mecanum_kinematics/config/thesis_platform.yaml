# The thesis's platform, Table 4.2 (Nexus Robot 4WD 100 mm Mecanum kit 10011 as modelled in ch. 4).
# rho_rear = rho1 (centre of mass to REAR axle), rho_front = rho2 (to FRONT axle), eqs. (3.55)-(3.62).
/**:
  ros__parameters:
    wheel_radius: 0.05          # R, m
    half_track: 0.18            # l, m
    rho_front: 0.2              # rho2, m
    rho_rear: 0.2               # rho1, m
    roller_angles: [0.7853981633974483, 0.7853981633974483, 0.7853981633974483, 0.7853981633974483]
    max_wheel_speed: 12.566370614359172   # 120 rpm (Table 4.2), rad/s
