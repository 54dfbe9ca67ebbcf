# Mass, inertia, footprint and chassis of one vehicle; published latched (transient local) on
# /vehicles/<id>/properties, overriding the parameter file.

string vehicle_id        # configured vehicle id
float64 mass             # kg, > 0
float64 yaw_inertia      # kg*m^2, about the vertical axis through the CG, > 0
float64 length           # m, footprint rectangle along body x, > 0
float64 width            # m, footprint rectangle along body y, > 0
float64 cg_to_front      # m, CG to front bumper along body x; NaN = length / 2
float64 cg_to_left       # m, CG to left side along body y; NaN = width / 2

# Chassis, for the tyre run-out after the impact. NaN = the run-out model's passenger-car
# default; so is 0 (what an unset field holds) in the four fields that must be > 0.
float64 wheelbase                 # m, front to rear axle, in (0, length]
float64 cg_to_front_axle          # m, CG behind the front axle along body x, in (0, wheelbase)
float64 track                     # m, between the left and right wheels' centres, in (0, width]
float64 cg_height                 # m, CG above the road, >= 0; 0 = no load transfer
float64 tyre_cornering_stiffness  # N/rad per tyre, > 0
# After the impact: each wheel's brake fraction (front left, front right, rear left, rear
# right), the longitudinal slip ratio: 0 rolling freely .. 1 locked; and the front wheels' steer.
float64[4] wheel_brake            # 1, each in [0, 1]
float64 steer                     # rad, counter-clockwise (to the left) positive, |steer| < pi/2
