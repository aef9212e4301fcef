format: 1
name: block_in_basket
prompt: put the red block in the basket
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: block
    shape:
      type: box
      size: [0.045, 0.045, 0.045]
    pose: [0.45, -0.15, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.08
    friction: 1.0
    rgba: [0.85, 0.15, 0.15, 1]
  - name: basket
    shape:
      type: basket
      inner_size: [0.18, 0.16, 0.07]
      wall_thickness: 0.006
    pose: [0.52, 0.1, 0.038, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.6
    friction: 1.0
    rgba: [0.62, 0.48, 0.33, 1]
    texture:
      type: noise
      colors:
      - [0.62, 0.48, 0.33, 1]
      - [0.55, 0.41, 0.27, 1]
      period_m: 0.03
      seed: 3
  - name: green_block
    shape:
      type: box
      size: [0.045, 0.045, 0.045]
    pose: [0.62, -0.15, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.08
    friction: 1.0
    rgba: [0.2, 0.7, 0.25, 1]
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
targets: [block]
context: [basket]
irrelevant: [green_block]
descriptions:
  block: a red block
  basket: a brown wicker basket
  green_block: a green block
relations:
- target: block
  context: basket
  dimensions: [x, y, z]
success:
  type: all
  of:
  - {type: inside, object: block, container: basket}
  - type: max_force
    objects: [green_block]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
