format: 1
name: pick_without_collision
prompt: pick up the yellow block from between the glasses and put it down on the right, without touching the glasses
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
      size: [0.04, 0.04, 0.04]
    pose: [0.5, -0.03, 0.02, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.06
    friction: 1.0
    rgba: [0.95, 0.8, 0.1, 1]
  - name: glass_left
    shape: {type: cylinder, radius: 0.03, height: 0.12}
    pose: [0.41, -0.03, 0.06, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.2
    friction: 1.0
    rgba: [0.7, 0.85, 0.95, 0.6]
  - name: glass_right
    shape: {type: cylinder, radius: 0.03, height: 0.12}
    pose: [0.59, -0.03, 0.06, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.2
    friction: 1.0
    rgba: [0.7, 0.85, 0.95, 0.6]
  - name: bottle
    shape: {type: cylinder, radius: 0.035, height: 0.2}
    pose: [0.5, -0.24, 0.1, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.5
    friction: 1.0
    rgba: [0.2, 0.5, 0.25, 1]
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
context: []
irrelevant: [glass_left, glass_right, bottle]
descriptions:
  block: a yellow block
  glass_left: the far glass
  glass_right: the near glass
  bottle: a dark green bottle
relations:
- target: block
  context: null
  dimensions: [x, y, z]
success:
  type: all
  of:
  - type: near_pose
    object: block
    position: [0.42, 0.18, 0.02]
    tolerance_m: 0.03
  - type: max_force
    objects: [glass_left, glass_right, bottle]
    limit_n: 1.0
  - {type: nothing_off_table}
constraints: {max_force_n: 1.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
