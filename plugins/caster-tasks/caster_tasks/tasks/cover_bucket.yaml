format: 1
name: cover_bucket
prompt: cover the bucket with the lid
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: bucket
    shape: {type: bucket, radius_top: 0.07, radius_bottom: 0.06, height: 0.12, thickness: 0.004, segments: 32}
    pose: [0.52, 0.12, 0.06, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.5
    friction: 1.0
    rgba: [0.2, 0.55, 0.3, 1]
  - name: lid
    shape: {type: cylinder, radius: 0.08, height: 0.01}
    pose: [0.45, -0.13, 0.005, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.1
    friction: 1.0
    rgba: [0.15, 0.4, 0.2, 1]
  - name: knob
    shape:
      type: box
      size: [0.04, 0.025, 0.035]
    pose: [0.45, -0.13, 0.0275, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.02
    friction: 1.0
    rgba: [0.1, 0.1, 0.1, 1]
    attached:
      parent: lid
      axis: [1.0, 0.0, 0.0]
      anchor: [0.0, 0.0, 0.005]
      range_rad: [-0.01, 0.01]
      initial_rad: 0.0
      damping: 0.5
  - name: box
    shape:
      type: box
      size: [0.08, 0.08, 0.08]
    pose: [0.66, -0.15, 0.04, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.3
    friction: 1.0
    rgba: [0.7, 0.55, 0.35, 1]
    texture:
      type: noise
      colors:
      - [0.62, 0.48, 0.33, 1]
      - [0.55, 0.41, 0.27, 1]
      period_m: 0.03
      seed: 3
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
context: [bucket]
irrelevant: [box]
descriptions:
  bucket: a tall green bucket
  lid: a flat dark green lid
  knob: the black knob on the lid
  box: a brown cardboard box
relations:
- target: lid
  context: bucket
  dimensions: [x, y, z]
success:
  type: all
  of:
  - type: near_pose
    object: lid
    relative_to: bucket
    position: [0.0, 0.0, 0.065]
    tolerance_m: 0.025
  - type: max_force
    objects: [box]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
