decimation: 4
scene:
  num_envs: 16
  env_spacing: 2.0
  terrain:
    init_state:
      pos:
      - 0.0
      - 0.0
      - 0.0
      rot:
      - 1.0
      - 0.0
      - 0.0
      - 0.0
      lin_vel:
      - 0.0
      - 0.0
      - 0.0
      ang_vel:
      - 0.0
      - 0.0
      - 0.0
      joint_pos:
        .*: 0.0
      joint_vel:
        .*: 0.0
    spec_fn: mjlab.entity.entity.EntityCfg.<lambda>.<locals>.<lambda>
    articulation: null
    sort_actuators: false
    lights:
    - name: sun
      body: world
      mode: fixed
      target: null
      type: directional
      castshadow: true
      pos:
      - 0.0
      - 0.0
      - 1.5
      dir:
      - 0.0
      - 0.0
      - -1.0
      cutoff: 45.0
      exponent: 10.0
      diffuse: null
      specular: null
      ambient: null
      active: true
      attenuation:
      - 1.0
      - 0.0
      - 0.0
    cameras: []
    textures:
    - name: groundplane
      type: 2d
      builtin: checker
      rgb1:
      - 0.2
      - 0.3
      - 0.4
      rgb2:
      - 0.1
      - 0.2
      - 0.3
      width: 300
      height: 300
      mark: edge
      markrgb:
      - 0.8
      - 0.8
      - 0.8
      random: 0.01
      file: null
      cubefiles: null
      gridsize: null
      gridlayout: null
      nchannel: 3
      hflip: false
      vflip: false
    materials:
    - name: groundplane
      rgba:
      - 1.0
      - 1.0
      - 1.0
      - 1.0
      texuniform: true
      texrepeat:
      - 4.0
      - 4.0
      reflectance: 0.2
      texture: groundplane
      geom_names_expr:
      - terrain$
    meshes: []
    geoms: []
    collisions: []
    terrain_type: generator
    terrain_generator:
      seed: 0
      curriculum: true
      size:
      - 10.0
      - 10.0
      border_width: 5.0
      border_height: 1.0
      num_rows: 10
      num_cols: 9
      color_scheme: height
      sub_terrains:
        flat:
          proportion: 0.3
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
        forest:
          proportion: 0.7
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
          density_range:
          - 0.02
          - 0.15
          radius_range:
          - 0.1
          - 0.3
          height: 2.0
          clear_radius: 1.0
          box_fraction: 0.3
        stairs_down:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            border_width: 1.5
            step_height_range:
            - 0.02
            - 0.2
            step_width: 0.3
            platform_width: 4.0
            holes: false
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        stairs_up:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            border_width: 1.5
            step_height_range:
            - 0.02
            - 0.2
            step_width: 0.3
            platform_width: 4.0
            holes: false
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        slope_down:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            slope_range_deg:
            - 0.0
            - 22.0
            platform_width: 2.0
            inverted: false
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        slope_up:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            slope_range_deg:
            - 0.0
            - 22.0
            platform_width: 2.0
            inverted: true
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        gaps:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            gap_width_range:
            - 0.05
            - 0.3
            ring_width: 1.2
            platform_width: 2.0
            gap_depth: 1.0
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        rough:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            noise_range:
            - 0.01
            - 0.06
            noise_step: 0.01
            downsampled_scale: null
            horizontal_scale: 0.1
            vertical_scale: 0.005
            base_thickness_ratio: 1.0
            border_width: 0.25
            scale_with_difficulty: false
          density_range:
          - 0.02
          - 0.06
          size_range:
          - 0.15
          - 0.35
          height_range:
          - 0.4
          - 1.5
          box_fraction: 0.6
          clear_radius: 1.2
        forest_rough:
          proportion: 1.0
          size:
          - 10.0
          - 10.0
          flat_patch_sampling: null
          base:
            proportion: 1.0
            size:
            - 10.0
            - 10.0
            flat_patch_sampling: null
            noise_range:
            - 0.01
            - 0.06
            noise_step: 0.01
            downsampled_scale: null
            horizontal_scale: 0.1
            vertical_scale: 0.005
            base_thickness_ratio: 1.0
            border_width: 0.25
            scale_with_difficulty: false
          density_range:
          - 0.02
          - 0.15
          radius_range:
          - 0.1
          - 0.3
          height: 2.0
          clear_radius: 1.0
          box_fraction: 0.3
      difficulty_range:
      - 0.0
      - 1.0
      add_lights: true
    env_spacing: 2.0
    max_init_terrain_level: 4
    num_envs: 16
    debug_vis: false
  entities:
    robot:
      init_state:
        pos:
        - 0
        - 0
        - 0.76
        rot:
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        lin_vel:
        - 0.0
        - 0.0
        - 0.0
        ang_vel:
        - 0.0
        - 0.0
        - 0.0
        joint_pos:
          .*_hip_pitch_joint: -0.312
          .*_knee_joint: 0.669
          .*_ankle_pitch_joint: -0.363
          .*_elbow_joint: 0.6
          left_shoulder_roll_joint: 0.2
          left_shoulder_pitch_joint: 0.2
          right_shoulder_roll_joint: -0.2
          right_shoulder_pitch_joint: 0.2
        joint_vel:
          .*: 0.0
      spec_fn: mjlab.asset_zoo.robots.unitree_g1.g1_constants.get_spec
      articulation:
        actuators:
        - target_names_expr:
          - .*_elbow_joint
          - .*_shoulder_pitch_joint
          - .*_shoulder_roll_joint
          - .*_shoulder_yaw_joint
          - .*_wrist_roll_joint
          transmission_type: joint
          armature: 0.003609725
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 14.25062309787429
          damping: 0.907222843292423
          effort_limit: 25.0
        - target_names_expr:
          - .*_hip_pitch_joint
          - .*_hip_yaw_joint
          - waist_yaw_joint
          transmission_type: joint
          armature: 0.01017752004132231
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 40.17923863450712
          damping: 2.557889775413375
          effort_limit: 88.0
        - target_names_expr:
          - .*_hip_roll_joint
          - .*_knee_joint
          transmission_type: joint
          armature: 0.025101924999999997
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 99.09842777666111
          damping: 6.308801853496639
          effort_limit: 139.0
        - target_names_expr:
          - .*_wrist_pitch_joint
          - .*_wrist_yaw_joint
          transmission_type: joint
          armature: 0.00425
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 16.77832748089279
          damping: 1.06814150219
          effort_limit: 5.0
        - target_names_expr:
          - waist_pitch_joint
          - waist_roll_joint
          transmission_type: joint
          armature: 0.00721945
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 28.50124619574858
          damping: 1.814445686584846
          effort_limit: 50.0
        - target_names_expr:
          - .*_ankle_pitch_joint
          - .*_ankle_roll_joint
          transmission_type: joint
          armature: 0.00721945
          frictionloss: null
          viscous_damping: null
          delay_min_lag: 0
          delay_max_lag: 0
          delay_hold_prob: 0.0
          delay_update_period: 0
          delay_per_env_phase: true
          stiffness: 28.50124619574858
          damping: 1.814445686584846
          effort_limit: 50.0
        soft_joint_pos_limit_factor: 0.9
      sort_actuators: false
      lights: []
      cameras: []
      textures: []
      materials: []
      meshes: []
      geoms: []
      collisions:
      - geom_names_expr:
        - .*_collision
        contype: 1
        conaffinity: 1
        condim:
          ^(left|right)_foot[1-7]_collision$: 3
          .*_collision: 1
        priority:
          ^(left|right)_foot[1-7]_collision$: 1
          .*: 0
        friction:
          ^(left|right)_foot[1-7]_collision$:
          - 0.6
        solref: null
        solimp: null
        margin: null
        gap: null
        solmix: null
        disable_other_geoms: true
    obstacle_0:
      init_state:
        pos:
        - 0.0
        - 0.0
        - -20.0
        rot:
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        lin_vel:
        - 0.0
        - 0.0
        - 0.0
        ang_vel:
        - 0.0
        - 0.0
        - 0.0
        joint_pos:
          .*: 0.0
        joint_vel:
          .*: 0.0
      spec_fn: focusnav.obstacles.moving.MovingObstacleCfg.__post_init__.<locals>.<lambda>
      articulation: null
      sort_actuators: false
      lights: []
      cameras: []
      textures: []
      materials: []
      meshes: []
      geoms: []
      collisions: []
      shape: cylinder
      size:
      - 0.25
      - 0.85
      speed_range:
      - 0.3
      - 1.2
      rgba:
      - 0.85
      - 0.2
      - 0.2
      - 1.0
    obstacle_1:
      init_state:
        pos:
        - 0.0
        - 0.0
        - -20.0
        rot:
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        lin_vel:
        - 0.0
        - 0.0
        - 0.0
        ang_vel:
        - 0.0
        - 0.0
        - 0.0
        joint_pos:
          .*: 0.0
        joint_vel:
          .*: 0.0
      spec_fn: focusnav.obstacles.moving.MovingObstacleCfg.__post_init__.<locals>.<lambda>
      articulation: null
      sort_actuators: false
      lights: []
      cameras: []
      textures: []
      materials: []
      meshes: []
      geoms: []
      collisions: []
      shape: box
      size:
      - 0.35
      - 0.25
      - 0.3
      speed_range:
      - 0.3
      - 1.2
      rgba:
      - 0.9
      - 0.35
      - 0.1
      - 1.0
    obstacle_2:
      init_state:
        pos:
        - 0.0
        - 0.0
        - -20.0
        rot:
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        lin_vel:
        - 0.0
        - 0.0
        - 0.0
        ang_vel:
        - 0.0
        - 0.0
        - 0.0
        joint_pos:
          .*: 0.0
        joint_vel:
          .*: 0.0
      spec_fn: focusnav.obstacles.moving.MovingObstacleCfg.__post_init__.<locals>.<lambda>
      articulation: null
      sort_actuators: false
      lights: []
      cameras: []
      textures: []
      materials: []
      meshes: []
      geoms: []
      collisions: []
      shape: cylinder
      size:
      - 0.25
      - 0.85
      speed_range:
      - 0.3
      - 1.2
      rgba:
      - 0.85
      - 0.2
      - 0.2
      - 1.0
    obstacle_3:
      init_state:
        pos:
        - 0.0
        - 0.0
        - -20.0
        rot:
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        lin_vel:
        - 0.0
        - 0.0
        - 0.0
        ang_vel:
        - 0.0
        - 0.0
        - 0.0
        joint_pos:
          .*: 0.0
        joint_vel:
          .*: 0.0
      spec_fn: focusnav.obstacles.moving.MovingObstacleCfg.__post_init__.<locals>.<lambda>
      articulation: null
      sort_actuators: false
      lights: []
      cameras: []
      textures: []
      materials: []
      meshes: []
      geoms: []
      collisions: []
      shape: box
      size:
      - 0.35
      - 0.25
      - 0.3
      speed_range:
      - 0.3
      - 1.2
      rgba:
      - 0.9
      - 0.35
      - 0.1
      - 1.0
  sensors:
  - name: foot_height_scan
    frame:
    - type: site
      name: left_foot
      entity: robot
    - type: site
      name: right_foot
      entity: robot
    pattern:
      rings:
      - radius: 0.03
        num_samples: 6
      include_center: true
      direction:
      - 0.0
      - 0.0
      - -1.0
    ray_alignment: yaw
    max_distance: 1.0
    exclude_parent_body: true
    include_geom_groups:
    - 0
    debug_vis: true
    viz:
      hit_color:
      - 1.0
      - 0.0
      - 1.0
      - 0.8
      miss_color:
      - 1.0
      - 0.0
      - 0.0
      - 0.4
      hit_sphere_color:
      - 1.0
      - 0.0
      - 1.0
      - 1.0
      hit_sphere_radius: 0.5
      show_rays: true
      show_normals: false
      normal_color:
      - 1.0
      - 1.0
      - 0.0
      - 1.0
      normal_length: 5.0
    reduction: min
  - name: feet_ground_contact
    primary:
      mode: subtree
      pattern: ^(left_ankle_roll_link|right_ankle_roll_link)$
      entity: robot
      exclude: []
    secondary:
      mode: body
      pattern: terrain
      entity: null
      exclude: []
    fields:
    - found
    - force
    reduce: netforce
    num_slots: 1
    secondary_policy: first
    track_air_time: true
    global_frame: false
    history_length: 0
    debug: false
  - name: self_collision
    primary:
      mode: subtree
      pattern: pelvis
      entity: robot
      exclude: []
    secondary:
      mode: subtree
      pattern: pelvis
      entity: robot
      exclude: []
    fields:
    - found
    - force
    reduce: none
    num_slots: 1
    secondary_policy: first
    track_air_time: false
    global_frame: false
    history_length: 4
    debug: false
  - name: obstacle_contact
    entity: robot
    body_pattern: .*
    groups:
    - 1
    - 4
  - name: illegal_contact
    entity: robot
    body_pattern: pelvis|torso_link
    groups:
    - 0
  - name: lidar
    frame:
      type: body
      name: torso_link
      entity: robot
    pattern:
      rays_per_frame: 20000
      elevation_range_deg:
      - -7.0
      - 52.0
      pattern_file: null
    ray_alignment: base
    max_distance: 40.0
    exclude_parent_body: true
    include_geom_groups:
    - 0
    - 1
    - 4
    debug_vis: false
    viz:
      hit_color:
      - 0.0
      - 1.0
      - 0.0
      - 0.8
      miss_color:
      - 1.0
      - 0.0
      - 0.0
      - 0.4
      hit_sphere_color:
      - 0.0
      - 1.0
      - 1.0
      - 1.0
      hit_sphere_radius: 0.5
      show_rays: false
      show_normals: false
      normal_color:
      - 1.0
      - 1.0
      - 0.0
      - 1.0
      normal_length: 5.0
    mount:
    - - 0.0002835
      - 3.0e-05
      - 0.428434
    - - 3.141592653589793
      - 0.0511
      - 0.0
    rate_hz: 10.0
    policy_dt: 0.02
    noise:
      enabled: true
      range_std: 0.01
      angle_std_deg: 0.1
      dropout: 0.02
      latency_frames: 0
      extrinsic_pos_std: 0.005
      extrinsic_rot_std_deg: 0.5
    self_occlusion: false
    seed: 0
    min_range: 0.1
    voxel_size: 0.1
    cloud_max_points: 4096
    grid:
      x_range:
      - -1.0
      - 4.0
      y_range:
      - -2.0
      - 2.0
      z_range:
      - -2.0
      - 1.0
      xy_resolution: 0.125
      z_resolution: 0.3
  - name: depth
    frame:
      type: body
      name: torso_link
      entity: robot
    pattern:
      width: 64
      height: 40
      fov_h_deg: 87.0
      fov_v_deg: 58.0
      min_range: 0.3
      max_range: 6.0
    ray_alignment: base
    max_distance: 12.0
    exclude_parent_body: true
    include_geom_groups:
    - 0
    - 1
    - 4
    debug_vis: false
    viz:
      hit_color:
      - 0.0
      - 1.0
      - 0.0
      - 0.8
      miss_color:
      - 1.0
      - 0.0
      - 0.0
      - 0.4
      hit_sphere_color:
      - 0.0
      - 1.0
      - 1.0
      - 1.0
      hit_sphere_radius: 0.5
      show_rays: false
      show_normals: false
      normal_color:
      - 1.0
      - 1.0
      - 0.0
      - 1.0
      normal_length: 5.0
    mount:
    - - 0.0576235
      - 0.01753
      - 0.42987
    - - 0.0
      - 0.8307767
      - 0.0
    rate_hz: 30.0
    policy_dt: 0.02
    noise:
      enabled: true
      range_std: 0.01
      angle_std_deg: 0.1
      dropout: 0.02
      latency_frames: 0
      extrinsic_pos_std: 0.005
      extrinsic_rot_std_deg: 0.5
    self_occlusion: false
    seed: 1
  extent: 2.0
  spec_fn: null
observations:
  teacher:
    terms:
      base_lin_vel:
        func: mjlab.envs.mdp.observations.builtin_sensor
        params:
          sensor_name: robot/imu_lin_vel
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.5
          n_max: 0.5
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      base_ang_vel:
        func: mjlab.envs.mdp.observations.builtin_sensor
        params:
          sensor_name: robot/imu_ang_vel
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.2
          n_max: 0.2
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      projected_gravity:
        func: mjlab.envs.mdp.observations.projected_gravity
        params: {}
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.05
          n_max: 0.05
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      joint_pos:
        func: mjlab.envs.mdp.observations.joint_pos_rel
        params:
          biased: true
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.01
          n_max: 0.01
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      joint_vel:
        func: mjlab.envs.mdp.observations.joint_vel_rel
        params: {}
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -1.5
          n_max: 1.5
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      actions:
        func: mjlab.envs.mdp.observations.last_action
        params: {}
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      command:
        func: mjlab.envs.mdp.observations.generated_commands
        params:
          command_name: goal
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
    concatenate_terms: true
    concatenate_dim: -1
    enable_corruption: true
    history_length: null
    flatten_history_dim: true
    nan_policy: disabled
    nan_check_per_term: true
  student:
    terms:
      base_ang_vel:
        func: mjlab.envs.mdp.observations.builtin_sensor
        params:
          sensor_name: robot/imu_ang_vel
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.2
          n_max: 0.2
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      projected_gravity:
        func: mjlab.envs.mdp.observations.projected_gravity
        params: {}
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.05
          n_max: 0.05
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      joint_pos:
        func: mjlab.envs.mdp.observations.joint_pos_rel
        params:
          biased: true
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -0.01
          n_max: 0.01
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      joint_vel:
        func: mjlab.envs.mdp.observations.joint_vel_rel
        params: {}
        noise:
          operation: add
          _tensor_cache: {}
          n_min: -1.5
          n_max: 1.5
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      actions:
        func: mjlab.envs.mdp.observations.last_action
        params: {}
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      command:
        func: mjlab.envs.mdp.observations.generated_commands
        params:
          command_name: goal
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
      cloud:
        func: focusnav.tasks.nav.mdp.observations.fused_point_cloud
        params:
          lidar_name: lidar
          depth_name: depth
          lidar_max_points: 1536
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
    concatenate_terms: false
    concatenate_dim: -1
    enable_corruption: true
    history_length: null
    flatten_history_dim: true
    nan_policy: disabled
    nan_check_per_term: true
  ground_truth:
    terms:
      stability:
        func: focusnav.tasks.nav.mdp.observations.stability
        params: {}
        noise: null
        clip: null
        scale: null
        delay_min_lag: 0
        delay_max_lag: 0
        delay_per_env: true
        delay_hold_prob: 0.0
        delay_update_period: 0
        delay_per_env_phase: true
        history_length: 0
        flatten_history_dim: true
    concatenate_terms: false
    concatenate_dim: -1
    enable_corruption: false
    history_length: null
    flatten_history_dim: true
    nan_policy: disabled
    nan_check_per_term: true
actions:
  joint_pos:
    entity_name: robot
    clip: null
    transmission_type: joint
    actuator_names:
    - .*
    scale:
      .*_elbow_joint: 0.43857731392336724
      .*_shoulder_pitch_joint: 0.43857731392336724
      .*_shoulder_roll_joint: 0.43857731392336724
      .*_shoulder_yaw_joint: 0.43857731392336724
      .*_wrist_roll_joint: 0.43857731392336724
      .*_hip_pitch_joint: 0.5475464629911068
      .*_hip_yaw_joint: 0.5475464629911068
      waist_yaw_joint: 0.5475464629911068
      .*_hip_roll_joint: 0.35066146637882434
      .*_knee_joint: 0.35066146637882434
      .*_wrist_pitch_joint: 0.07450087032950714
      .*_wrist_yaw_joint: 0.07450087032950714
      waist_pitch_joint: 0.43857731392336724
      waist_roll_joint: 0.43857731392336724
      .*_ankle_pitch_joint: 0.43857731392336724
      .*_ankle_roll_joint: 0.43857731392336724
    offset: 0.0
    preserve_order: false
    use_default_offset: true
events:
  reset_base:
    func: mjlab.envs.mdp.events.reset_root_state_uniform
    params:
      pose_range:
        x:
        - -0.5
        - 0.5
        y:
        - -0.5
        - 0.5
        z:
        - 0.01
        - 0.05
        yaw:
        - -3.14
        - 3.14
      velocity_range: {}
    mode: reset
    interval_range_s: null
    is_global_time: false
    min_step_count_between_reset: 0
  reset_robot_joints:
    func: mjlab.envs.mdp.events.reset_joints_by_offset
    params:
      position_range:
      - 0.0
      - 0.0
      velocity_range:
      - 0.0
      - 0.0
      asset_cfg:
        name: robot
        joint_names:
        - .*
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
    mode: reset
    interval_range_s: null
    is_global_time: false
    min_step_count_between_reset: 0
  push_robot:
    func: mjlab.envs.mdp.events.push_by_setting_velocity
    params:
      velocity_range:
        x:
        - -0.5
        - 0.5
        y:
        - -0.5
        - 0.5
        z:
        - -0.4
        - 0.4
        roll:
        - -0.52
        - 0.52
        pitch:
        - -0.52
        - 0.52
        yaw:
        - -0.78
        - 0.78
    mode: interval
    interval_range_s:
    - 1.0
    - 3.0
    is_global_time: false
    min_step_count_between_reset: 0
  foot_friction:
    func: mjlab.envs.mdp.dr.geom.geom_friction
    params:
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names:
        - left_foot1_collision
        - left_foot2_collision
        - left_foot3_collision
        - left_foot4_collision
        - left_foot5_collision
        - left_foot6_collision
        - left_foot7_collision
        - right_foot1_collision
        - right_foot2_collision
        - right_foot3_collision
        - right_foot4_collision
        - right_foot5_collision
        - right_foot6_collision
        - right_foot7_collision
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
      operation: abs
      ranges:
      - 0.5
      - 1.25
      shared_random: true
    mode: startup
    interval_range_s: null
    is_global_time: false
    min_step_count_between_reset: 0
  encoder_bias:
    func: mjlab.envs.mdp.dr.joint.encoder_bias
    params:
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
      bias_range:
      - -0.015
      - 0.015
    mode: startup
    interval_range_s: null
    is_global_time: false
    min_step_count_between_reset: 0
  base_com:
    func: mjlab.envs.mdp.dr.body.body_com_offset
    params:
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names:
        - torso_link
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
      operation: add
      ranges:
        '0':
        - -0.025
        - 0.025
        '1':
        - -0.025
        - 0.025
        '2':
        - -0.03
        - 0.03
    mode: startup
    interval_range_s: null
    is_global_time: false
    min_step_count_between_reset: 0
seed: 0
sim:
  nconmax: 80
  njmax: 1500
  contact_sensor_maxmatch: 500
  broadphase: null
  broadphase_filter: null
  ls_parallel: null
  mujoco:
    timestep: 0.005
    integrator: implicitfast
    impratio: 1.0
    cone: pyramidal
    jacobian: auto
    solver: newton
    iterations: 10
    tolerance: 1.0e-08
    ls_iterations: 20
    ls_tolerance: 0.01
    ccd_iterations: 500
    gravity:
    - 0.0
    - 0.0
    - -9.81
    disableflags: []
    enableflags: []
  nan_guard:
    enabled: false
    buffer_size: 100
    output_dir: /tmp/mjlab/nan_dumps
    max_envs_to_dump: 5
  backend: mujoco-c
  num_threads: 0
viewer:
  origin_type: 4
  height: 240
  width: 320
  enable_reflections: true
  enable_shadows: true
  geom_group:
  - 1
  - 1
  - 1
  - 0
  - 0
  - 0
  site_group:
  - 1
  - 1
  - 1
  - 0
  - 0
  - 0
  env_idx: 0
  max_extra_envs: 2
  reward_bar_max_terms: 20
  distance: 3.0
  elevation: -5.0
  azimuth: 90.0
  fovy: null
  lookat:
  - 0.0
  - 0.0
  - 0.0
  entity_name: robot
  body_name: torso_link
episode_length_s: 20.0
rewards:
  upright:
    func: mjlab.tasks.velocity.mdp.rewards.upright
    params:
      std: 0.4472135954999579
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names:
        - torso_link
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
    weight: 1.0
  pose:
    func: mjlab.tasks.velocity.mdp.rewards.variable_posture
    params:
      asset_cfg:
        name: robot
        joint_names:
        - .*
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
      command_name: gait
      std_standing:
        .*: 0.05
      std_walking:
        .*hip_pitch.*: 0.3
        .*hip_roll.*: 0.15
        .*hip_yaw.*: 0.15
        .*knee.*: 0.35
        .*ankle_pitch.*: 0.25
        .*ankle_roll.*: 0.1
        .*waist_yaw.*: 0.2
        .*waist_roll.*: 0.08
        .*waist_pitch.*: 0.1
        .*shoulder_pitch.*: 0.15
        .*shoulder_roll.*: 0.15
        .*shoulder_yaw.*: 0.1
        .*elbow.*: 0.15
        .*wrist.*: 0.3
      std_running:
        .*hip_pitch.*: 0.5
        .*hip_roll.*: 0.2
        .*hip_yaw.*: 0.2
        .*knee.*: 0.6
        .*ankle_pitch.*: 0.35
        .*ankle_roll.*: 0.15
        .*waist_yaw.*: 0.3
        .*waist_roll.*: 0.08
        .*waist_pitch.*: 0.2
        .*shoulder_pitch.*: 0.5
        .*shoulder_roll.*: 0.2
        .*shoulder_yaw.*: 0.15
        .*elbow.*: 0.35
        .*wrist.*: 0.3
      walking_threshold: 0.05
      running_threshold: 1.5
    weight: 1.0
  body_ang_vel:
    func: mjlab.tasks.velocity.mdp.rewards.body_angular_velocity_penalty
    params:
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names:
        - torso_link
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names: null
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
    weight: -0.05
  angular_momentum:
    func: mjlab.tasks.velocity.mdp.rewards.angular_momentum_penalty
    params:
      sensor_name: robot/root_angmom
    weight: -0.02
  dof_pos_limits:
    func: mjlab.envs.mdp.rewards.joint_pos_limits
    params: {}
    weight: -1.0
  action_rate_l2:
    func: mjlab.envs.mdp.rewards.action_rate_l2
    params: {}
    weight: -0.1
  air_time:
    func: mjlab.tasks.velocity.mdp.rewards.feet_air_time
    params:
      sensor_name: feet_ground_contact
      threshold_min: 0.05
      threshold_max: 0.5
      command_name: gait
      command_threshold: 0.5
    weight: 0.0
  foot_clearance:
    func: mjlab.tasks.velocity.mdp.rewards.feet_clearance
    params:
      target_height: 0.1
      height_sensor_name: foot_height_scan
      command_name: gait
      command_threshold: 0.05
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names:
        - left_foot
        - right_foot
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
    weight: -2.0
  foot_swing_height:
    func: mjlab.tasks.velocity.mdp.rewards.feet_swing_height
    params:
      sensor_name: feet_ground_contact
      height_sensor_name: foot_height_scan
      target_height: 0.1
      command_name: gait
      command_threshold: 0.05
    weight: -0.25
  foot_slip:
    func: mjlab.tasks.velocity.mdp.rewards.feet_slip
    params:
      sensor_name: feet_ground_contact
      command_name: gait
      command_threshold: 0.05
      asset_cfg:
        name: robot
        joint_names: null
        joint_ids: slice(None, None, None)
        body_names: null
        body_ids: slice(None, None, None)
        geom_names: null
        geom_ids: slice(None, None, None)
        site_names:
        - left_foot
        - right_foot
        site_ids: slice(None, None, None)
        actuator_names: null
        actuator_ids: slice(None, None, None)
        tendon_names: null
        tendon_ids: slice(None, None, None)
        camera_names: null
        camera_ids: slice(None, None, None)
        light_names: null
        light_ids: slice(None, None, None)
        material_names: null
        material_ids: slice(None, None, None)
        texture_names: null
        texture_ids: slice(None, None, None)
        pair_names: null
        pair_ids: slice(None, None, None)
        preserve_order: false
    weight: -0.1
  soft_landing:
    func: mjlab.tasks.velocity.mdp.rewards.soft_landing
    params:
      sensor_name: feet_ground_contact
      command_name: gait
      command_threshold: 0.05
    weight: -1.0e-05
  self_collisions:
    func: mjlab.tasks.velocity.mdp.rewards.self_collision_cost
    params:
      sensor_name: self_collision
      force_threshold: 10.0
    weight: -1.0
  task:
    func: focusnav.tasks.nav.mdp.rewards.track_target_position
    params:
      command_name: goal
      window_fraction: 0.25
      min_window: 1.0
    weight: 10.0
  orientation:
    func: focusnav.tasks.nav.mdp.rewards.track_target_orientation
    params:
      command_name: goal
      delta_yaw: 1.0
    weight: 0.5
  obstacle_collision:
    func: focusnav.tasks.nav.mdp.rewards.obstacle_collision
    params:
      sensor_names:
      - obstacle_contact
    weight: -2.0
  velocity_direction:
    func: focusnav.tasks.nav.mdp.shaping.velocity_direction
    params:
      command_name: goal
    weight: 2.0
  reaching_target:
    func: focusnav.tasks.nav.mdp.shaping.reaching_target
    params:
      command_name: goal
      radius: 0.2
      window: 2.0
    weight: 1.0
  stall:
    func: focusnav.tasks.nav.mdp.shaping.stall
    params:
      command_name: goal
    weight: -1.0
  fall:
    func: focusnav.tasks.nav.mdp.shaping.failed
    params:
      exclude:
      - no_moving
    weight: -500.0
terminations:
  time_out:
    func: mjlab.envs.mdp.terminations.time_out
    params: {}
    time_out: true
  fell_over:
    func: mjlab.envs.mdp.terminations.bad_orientation
    params:
      limit_angle: 1.0471975511965976
    time_out: false
  out_of_terrain_bounds:
    func: mjlab.tasks.velocity.mdp.terminations.out_of_terrain_bounds
    params: {}
    time_out: true
  goal_time_out:
    func: focusnav.tasks.nav.mdp.terminations.goal_time_out
    params:
      command_name: goal
    time_out: true
  illegal_contact:
    func: mjlab.tasks.velocity.mdp.terminations.illegal_contact
    params:
      sensor_name: illegal_contact
    time_out: false
  nan_detection:
    func: mjlab.envs.mdp.terminations.nan_detection
    params: {}
    time_out: false
  state_blow_up:
    func: focusnav.tasks.nav.mdp.terminations.state_blow_up
    params: {}
    time_out: false
commands:
  goal:
    resampling_time_range:
    - 1000000000.0
    - 1000000000.0
    debug_vis: false
    entity_name: robot
    distance_range:
    - 1.5
    - 6.0
    min_goal_distance: 1.0
    goal_redraws: 8
    heading_range:
    - -3.141592653589793
    - 3.141592653589793
    speed_range:
    - 0.4
    - 0.6
    turn_rate: 1.0
    time_slack: 1.0
    success_radius: 0.3
    tile_half: 5.0
    tile_margin: 0.5
    reachability: true
    line_spacing: 0.1
    gap_depth: 0.5
    gap_radius: 0.3
    clearance: 0.3
    step_over: 0.4
    obstacle_names:
    - obstacle_0
    - obstacle_1
    - obstacle_2
    - obstacle_3
    obstacle_cross_prob: 0.5
    crowd_names: []
    crowd_cross_prob: 0.75
    collision_sensor_names:
    - obstacle_contact
    metric_cell: 0.1
    stability_k: null
    end_at_arrival: false
    record_episodes: false
    episode_log_size: 10000
  gait:
    resampling_time_range:
    - 1000000000.0
    - 1000000000.0
    debug_vis: false
    goal_command_name: goal
    success_radius: 0.3
    max_speed: 1.0
curriculum:
  terrain_levels:
    func: focusnav.tasks.nav.mdp.curriculums.terrain_levels_nav
    params:
      command_name: goal
  velocity_bias:
    func: focusnav.tasks.nav.mdp.bias_decay.VelocityBiasDecay
    params:
      bias_name: velocity_direction
      task_name: task
      task_max: 1.0
      threshold: 0.5
      decay_steps: 2400
      horizon: 200.0
metrics:
  mean_action_acc:
    func: mjlab.envs.mdp.metrics.mean_action_acc
    params: {}
    per_substep: false
    reduce: mean
recorders:
  goal_terminal_state:
    func: focusnav.tasks.nav.mdp.recorders.GoalTerminalState
    params:
      command_name: goal
is_finite_horizon: false
auto_reset: true
scale_rewards_by_dt: true
grid:
  x_range:
  - -1.0
  - 4.0
  y_range:
  - -2.0
  - 2.0
  z_range:
  - -2.0
  - 1.0
  xy_resolution: 0.125
  z_resolution: 0.3
