format: 1
name: draw_on_whiteboard
prompt: draw a straight line on the whiteboard with the marker
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: whiteboard
    shape:
      type: box
      size: [0.3, 0.4, 0.01]
    pose: [0.48, 0.08, 0.005, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 1.5
    friction: 1.0
    rgba: [0.97, 0.97, 0.97, 1]
  - name: marker
    shape: {type: box, size: [0.03, 0.03, 0.15]}
    pose: [0.42, -0.24, 0.075, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.03
    friction: 1.0
    rgba: [0.1, 0.7, 0.25, 1]
  - name: eraser
    shape:
      type: box
      size: [0.05, 0.1, 0.03]
    pose: [0.62, 0.08, 0.025, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.05
    friction: 1.0
    rgba: [0.2, 0.2, 0.2, 1]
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
targets: [marker]
context: [whiteboard]
irrelevant: [eraser]
descriptions:
  whiteboard: a white whiteboard
  marker: a green marker
  eraser: a dark grey eraser
relations:
- target: marker
  context: whiteboard
  dimensions: [x, y, z]
success:
  type: all
  of:
  - type: trace_matches
    tool: marker
    tip: [0.0, 0.0, -0.075]
    surface: whiteboard
    stroke:
    - [-0.05, 0.0]
    - [0.05, 0.0]
    mean_tolerance_m: 0.02
    coverage_tolerance_m: 0.02
  - type: max_force
    objects: [eraser]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 217, fps: 24.0}
horizon_s: 8.0
