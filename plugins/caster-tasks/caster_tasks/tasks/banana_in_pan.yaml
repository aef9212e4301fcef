format: 1
name: banana_in_pan
prompt: put the banana in the pan
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: banana
    shape: {type: capsule, radius: 0.018, length: 0.13}
    pose: [0.45, -0.15, 0.018, 0.707106781, 0.0, 0.707106781, 0.0]
    mass_kg: 0.12
    friction: 1.0
    rgba: [0.95, 0.85, 0.2, 1]
  - name: pan
    shape: {type: pan, radius: 0.11, wall_height: 0.045, handle_length: 0.12, segments: 32}
    pose: [0.5, 0.1, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.8
    friction: 1.0
    rgba: [0.15, 0.15, 0.17, 1]
  - name: mug
    shape: {type: bucket, radius_top: 0.042, radius_bottom: 0.04, height: 0.095, thickness: 0.004}
    pose: [0.62, -0.17, 0.0475, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.3
    friction: 1.0
    rgba: [0.9, 0.9, 0.85, 1]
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
targets: [banana]
context: [pan]
irrelevant: [mug]
descriptions:
  banana: a yellow banana
  pan: a black frying pan
  mug: a white mug
relations:
- target: banana
  context: pan
  dimensions: [x, y, z]
success:
  type: all
  of:
  - {type: inside, object: banana, container: pan}
  - type: max_force
    objects: [mug]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
