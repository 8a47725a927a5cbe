# The stock Nexus Robot 10011 kit (100 mm Mecanum wheels). Values marked UNCONFIRMED come from
# public product descriptions and photos, not from a measurement of our vehicle: measure yours.
/**:
  ros__parameters:
    wheel_radius: 0.05          # 100 mm wheel diameter (vendor)
    half_track: 0.15            # UNCONFIRMED: wheel centres about +-0.15 m from the middle
    rho_front: 0.15             # UNCONFIRMED: wheel centres about +-0.15 m fore/aft, C in the middle
    rho_rear: 0.15              # UNCONFIRMED
    roller_angles: [0.7853981633974483, 0.7853981633974483, 0.7853981633974483, 0.7853981633974483]
    max_wheel_speed: 12.566370614359172   # 120 rpm no-load after the 64:1 gearbox (vendor)
