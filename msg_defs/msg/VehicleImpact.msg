# What one impact did to one vehicle. Vectors in the world frame of the ImpactResult header.

string vehicle_id
PlanarState pre_impact               # state at the header's stamp (contact), as used by the solver
PlanarState post_impact              # state right after the impulse (same pose, new velocities)
geometry_msgs/Vector3 lever_arm      # m, from this vehicle's CG to the impulse point (z = 0)
geometry_msgs/Vector3 delta_v        # m/s, post minus pre CG velocity (z = 0)
float64 delta_v_magnitude            # m/s
float64 pdof                         # deg, principal direction of force, clockwise from the nose in [0, 360) (90 = from the right); NaN for a barrier
uint8 pdof_clock                     # 1..12, PDOF as a clock position (12 = frontal); 0 for a barrier
float64 delta_yaw_rate               # rad/s, post minus pre yaw rate
float64 ees                          # m/s, energy equivalent speed
float64 kinetic_energy_before        # J, translational + rotational
float64 kinetic_energy_after         # J
bool fixed                           # true if this vehicle is a fixed barrier
