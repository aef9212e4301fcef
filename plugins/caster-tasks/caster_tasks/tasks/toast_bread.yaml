format: 1
name: toast_bread
prompt: put the slice of bread into the toaster
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: toaster
    shape:
      type: toaster
      size: [0.16, 0.13, 0.1]
      slot_size: [0.12, 0.03, 0.06]
      slots: 2
      slot_gap: 0.02
    pose: [0.55, 0.12, 0.05, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 1.5
    friction: 1.0
    rgba: [0.8, 0.8, 0.82, 1]
  - name: bread
    shape:
      type: box
      size: [0.1, 0.014, 0.1]
    pose: [0.45, -0.13, 0.05, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.03
    friction: 1.0
    rgba: [0.85, 0.65, 0.35, 1]
  - name: butter
    shape:
      type: box
      size: [0.06, 0.04, 0.03]
    pose: [0.62, -0.12, 0.015, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.1
    friction: 1.0
    rgba: [1.0, 0.92, 0.5, 1]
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
targets: [bread]
context: [toaster]
irrelevant: [butter]
descriptions:
  toaster: a silver toaster
  bread: a golden slice of bread
  butter: a pale yellow block of butter
relations:
- target: bread
  context: toaster
  dimensions: [x, y, z]
success:
  type: all
  of:
  - {type: inside, object: bread, container: toaster}
  - {type: upright, object: bread, max_tilt_deg: 20.0}
  - type: max_force
    objects: [butter]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 193, fps: 24.0}
horizon_s: 7.0
