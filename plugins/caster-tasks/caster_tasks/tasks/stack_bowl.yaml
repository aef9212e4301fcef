format: 1
name: stack_bowl
prompt: put the small bowl into the big bowl
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: small_bowl
    shape: {type: bowl, radius: 0.055, height: 0.045, thickness: 0.004, segments: 32}
    pose: [0.46, -0.13, 0.0225, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.15
    friction: 1.0
    rgba: [0.3, 0.65, 0.75, 1]
  - name: big_bowl
    shape: {type: bowl, radius: 0.095, height: 0.065, thickness: 0.004, segments: 32}
    pose: [0.5, 0.11, 0.0325, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.35
    friction: 1.0
    rgba: [0.95, 0.9, 0.8, 1]
  - name: spoon
    shape:
      type: box
      size: [0.15, 0.02, 0.01]
    pose: [0.66, -0.1, 0.005, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.03
    friction: 1.0
    rgba: [0.8, 0.8, 0.82, 1]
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
targets: [small_bowl]
context: [big_bowl]
irrelevant: [spoon]
descriptions:
  small_bowl: a turquoise bowl
  big_bowl: a cream bowl
  spoon: a silver spoon
relations:
- target: small_bowl
  context: big_bowl
  dimensions: [x, y, z]
success:
  type: all
  of:
  - {type: inside, object: small_bowl, container: big_bowl}
  - type: max_force
    objects: [spoon]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
