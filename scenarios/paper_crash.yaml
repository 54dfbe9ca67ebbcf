# The crash of J. Zalewski's paper ("Analysis of a road accident in the aspect of
# mechanics of a frontal crash between two vehicles"): an oblique frontal
# collision of a 2005 Audi A8 (vehicle 1) and a 2002-2005 Mazda 6 (vehicle 2), in the world frame
# (REP 103, x east-ish, y left, yaw counter-clockwise).
#
# From the paper (Tab. 1 and Sec. 4): masses 2300 / 1750 kg, yaw inertias 4277 / 2730 kg*m^2,
# speeds before the crash 54 / 43 km/h, velocity angles -5 / 190 deg, yaw rates 0.38 / 1.29 1/s,
# contact normal at 18 deg (rho_A = 23 deg, rho_M = 8 deg), lever arms t_A = 0.402 m and
# t_M = 0.097 m (not printed; from Tab. 2 as dw * I / S over its two consistent rows,
# docs/mechanics.md).
#
# Placement: the vehicles are put where, 0.4037 s after the start, the Audi's front-left corner
# touches the Mazda's front face with the Mazda's face normal at 18 + 180 deg, so the detected
# normal (from the Audi into the Mazda) is 18 deg, the impulse point lies 0.097 m left of the
# Mazda's centre line (t_M) and 0.402 m off the Audi's CG line (t_A). That needs headings of
# -13.32 deg (Audi) and 198 deg (Mazda) at contact, i.e. drift angles of 8.3 and 8 deg, which
# PC-Crash's protocol allows for ("angle of the vehicle" and "angle of speed" differ). Initial
# poses = contact poses moved back along the constant velocities and yaw rates by 0.4037 s.
#
# Dimensions: manufacturers' length and width; CG positions are estimates (about 47 % and 42 %
# of the wheelbase behind the front axle), not given in the paper.
#
# Chassis, for the tyre run-out: wheelbase and (front) track are manufacturer data (Audi A8 D3,
# 2002-2009: 2.944 m, 1.629 m; Mazda 6 GG, 2002-2007: 2.675 m, 1.540 m). cg_to_front_axle_m is
# the CG estimate above (0.47 * 2.944 m, 0.42 * 2.675 m); with cg_to_front_m it puts the front
# axle 0.946 m and 0.926 m behind the front bumpers (the cars' front overhangs are about
# 0.9-1.0 m). CG heights are the paper's, for the laden cars (Sec. 2, after its ref. [13]).
# The paper says nothing of braking or steering after the impact. Assumed here: both drivers
# brake hard (wheels: braked, slip 0.15 on all four, as an ABS holds them) and do not steer;
# with free-rolling wheels (wheels: rolling) the cars would coast on rolling resistance for
# about 40 s and 100 m. Tyre cornering stiffness is the model's default.
name: paper_crash
description: Zalewski, oblique frontal crash, Audi A8 (2300 kg) vs Mazda 6 (1750 kg)
world_frame: map
sample_rate_hz: 100.0
duration_s: 5.0
runout:
  model: tyres             # the planar car on four tyres (simple: the CG's Coulomb slide)
  friction: 0.8            # tyre-road, dry asphalt (the paper's mu = 0.8)
  rolling_resistance: 0.015
vehicles:
  - id: audi
    mass_kg: 2300.0
    yaw_inertia_kg_m2: 4277.0
    length_m: 5.051
    width_m: 1.894
    cg_to_front_m: 2.33
    wheelbase_m: 2.944
    cg_to_front_axle_m: 1.384
    track_m: 1.629
    cg_height_m: 0.558
    wheels: braked
    position_m: [-8.5179, 0.1429]
    yaw_deg: -22.1055
    speed_kmh: 54.0
    velocity_angle_deg: -5.0
    yaw_rate_rad_s: 0.38
  - id: mazda
    mass_kg: 1750.0
    yaw_inertia_kg_m2: 2730.0
    length_m: 4.675
    width_m: 1.780
    cg_to_front_m: 2.05
    wheelbase_m: 2.675
    cg_to_front_axle_m: 1.124
    track_m: 1.540
    cg_height_m: 0.573
    wheels: braked
    position_m: [6.6684, 1.5631]
    yaw_deg: 168.1619
    speed_kmh: 43.0
    velocity_angle_deg: 190.0
    yaw_rate_rad_s: 1.29
