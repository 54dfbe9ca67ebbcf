# The run-outs of the paper's two cars (Zalewski: Audi A8 vs Mazda 6) after the impact, on
# their tyres: python -m crash_analysis runout scenarios/runout_example.yaml [--json]
# (format: docs/runout.md). SI units, REP 103 world frame.
#
# Start states: the post-impact states of scenarios/paper_crash_impact_world.yaml solved with
# the shipped solver settings (solve ... --model kudlich_slibar --restitution 0.1
# --friction 0.3): positions and headings at contact, the velocities and yaw rates after it.
# Wheel states are assumptions: the Audi's front-left wheel jammed (locked) by the crush of
# its front-left corner, the Mazda's driver braking hard with ABS.
#
# Chassis: manufacturers' wheelbases and tracks (Audi A8 D3, Mazda 6 GG); CG positions and
# heights are estimates (about 47 % and 42 % of the wheelbase behind the front axle), not
# given in the paper. Tyre cornering stiffness: the model's default (0.17 of the static load
# per degree, per tyre). The two cars move independently: their footprints overlap at the
# start (the contact), and they never collide again in this command.
description: Zalewski's Audi A8 and Mazda 6 after their oblique frontal crash
road:
  friction: 0.8              # dry asphalt, the paper's mu
  rolling_resistance: 0.015
max_time_s: 60.0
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
    cg_height_m: 0.55
    position_m: [-2.311655, -0.328414]
    yaw_rad: -0.0872664626     # -5 deg
    velocity_mps: [3.395, -4.089]
    yaw_rate_rad_s: -1.039
    wheels: [locked, rolling, rolling, rolling]
    steer_rad: 0.0
  - id: mazda
    mass_kg: 1750.0
    yaw_inertia_kg_m2: 2730.0
    length_m: 4.675
    width_m: 1.780
    cg_to_front_m: 2.05
    wheelbase_m: 2.675
    cg_to_front_axle_m: 1.124
    track_m: 1.540
    cg_height_m: 0.53
    position_m: [1.967244, 0.741188]
    yaw_rad: 3.3161255788      # 190 deg
    velocity_mps: [3.415, 1.582]
    yaw_rate_rad_s: 3.891
    wheels: braked             # all four at slip ratio 0.15
