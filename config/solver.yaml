# Parameters of the solver node (`ros2 run crash_analysis solver --ros-args --params-file
# config/solver.yaml`). Every parameter the node declares is here with its default, except the
# vehicles, which are the paper's crash (scenarios/paper_crash.yaml). Units in the comments.
solver:
  ros__parameters:
    use_sim_time: false            # true: stamps and timers follow /clock
    world_frame: map               # read-only; frame_id every input must carry
    vehicle_ids: [audi, mazda]     # read-only; the first is vehicle 1 of a pair
    model: kudlich_slibar          # smooth | kudlich_slibar | brach
    restitution: 0.1               # 1, in [0, 1]
    friction: 0.3                  # 1, inter-vehicle friction (kudlich_slibar), >= 0
    impulse_ratio: 1.0             # 1, brach Pt/Pn (fraction of mu0 if impulse_ratio_of_critical)
    impulse_ratio_of_critical: true
    impulse_point: first_contact   # read-only; first_contact | crush_centroid
    crush_depth: 0.1               # read-only; m, penetration used by crush_centroid
    separation_margin: 0.05        # read-only; m, gap that ends a contact episode
    contact_time_tolerance: 1.0e-06  # read-only; s
    stale_timeout: 0.5             # read-only; s of input time
    diagnostics_period: 1.0        # s, wall clock
    impacts_topic: /crash_analysis/impacts   # read-only
    warm_up_horizon: 0.1           # read-only; s of input time, 0 = off
    executor: events               # read-only; events | single (rclpy executor)
    rerun: ''                      # read-only; '' off, spawn, a viewer URL, or a path ending in .rrd
    vehicles:
      audi:
        input: state               # read-only; state | odometry
        topic: ''                  # read-only; '' = /vehicles/audi/state (or /odom)
        mass: 2300.0               # kg
        yaw_inertia: 4277.0        # kg*m^2
        length: 5.051              # read-only; m
        width: 1.894               # read-only; m
        cg_to_front: 2.33          # read-only; m, .nan = length / 2
        cg_to_left: .nan           # read-only; m, .nan = width / 2
        fixed: false
      mazda:
        input: state
        topic: ''
        mass: 1750.0
        yaw_inertia: 2730.0
        length: 4.675
        width: 1.780
        cg_to_front: 2.05
        cg_to_left: .nan
        fixed: false
    qos_overrides:                 # QoSOverridingOptions: history, depth, reliability, durability
      /crash_analysis/impacts:
        publisher:
          depth: 100
          reliability: reliable
          durability: transient_local
