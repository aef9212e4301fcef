format: 1
name: pile_blocks
prompt: 'pile the blocks: the green block on the blue block, the red block on the green block'
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: blue_block
    shape: &id001
      type: box
      size: [0.045, 0.045, 0.045]
    pose: [0.5, 0.1, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.08
    friction: 1.0
    rgba: [0.15, 0.3, 0.85, 1]
  - name: green_block
    shape: *id001
    pose: [0.45, -0.1, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.08
    friction: 1.0
    rgba: [0.2, 0.7, 0.25, 1]
  - name: red_block
    shape: *id001
    pose: [0.58, -0.14, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.08
    friction: 1.0
    rgba: [0.85, 0.15, 0.15, 1]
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
targets: [green_block, red_block]
context: [blue_block]
irrelevant: []
descriptions:
  blue_block: a blue block
  green_block: a green block
  red_block: a red block
relations:
- target: green_block
  context: blue_block
  dimensions: [x, y, z]
- target: red_block
  context: green_block
  dimensions: [x, y, z]
success:
  type: stacked
  objects: [blue_block, green_block, red_block]
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 313, fps: 24.0}
horizon_s: 12.0
