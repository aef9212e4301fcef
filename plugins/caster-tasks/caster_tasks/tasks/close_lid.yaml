format: 1
name: close_lid
prompt: close the lid of the box
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: chest
    shape:
      type: basket
      inner_size: [0.16, 0.2, 0.09]
      wall_thickness: 0.005
    pose: [0.58, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 2.0
    friction: 1.0
    rgba: [0.55, 0.35, 0.2, 1]
    texture:
      type: noise
      colors:
      - [0.62, 0.48, 0.33, 1]
      - [0.55, 0.41, 0.27, 1]
      period_m: 0.03
      seed: 3
  - name: lid
    shape:
      type: box
      size: [0.17, 0.21, 0.01]
    pose: [0.58, 0.0, 0.105, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.15
    friction: 1.0
    rgba: [0.45, 0.28, 0.15, 1]
    attached:
      parent: chest
      axis: [0.0, -1.0, 0.0]
      anchor: [-0.085, 0.0, 0.05]
      range_rad: [0.0, 1.8]
      initial_rad: 1.75
      damping: 0.02
  - name: cup
    shape: {type: cylinder, radius: 0.035, height: 0.09}
    pose: [0.42, 0.19, 0.045, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.2
    friction: 1.0
    rgba: [0.85, 0.3, 0.25, 1]
  cameras:
  - name: front
    width: 640
    height: 480
    fovy_deg: 45.0
    position: [1.0, 0.0, 0.62]
    look_at: [0.5, 0.0, 0.02]
  - name: top
    width: 640
    height: 480
    fovy_deg: 45.0
    position: [0.5, 0.0, 1.2]
    look_at: [0.5, 0.0, 0.0]
targets: [lid]
context: [chest]
irrelevant: [cup]
descriptions:
  chest: a big brown wooden chest
  lid: the dark brown lid of the chest
  cup: a red cup
relations:
- target: lid
  context: chest
  dimensions: [rotation]
success:
  type: all
  of:
  - {type: hinge_angle, object: lid, max_rad: 0.1}
  - type: max_force
    objects: [cup]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
