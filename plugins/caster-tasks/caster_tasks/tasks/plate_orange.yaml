format: 1
name: plate_orange
prompt: put the orange on the plate
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: orange
    shape: {type: sphere, radius: 0.032}
    pose: [0.45, -0.14, 0.032, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.15
    friction: 1.0
    rgba: [1.0, 0.55, 0.05, 1]
  - name: plate
    shape:
      type: tray
      size: [0.22, 0.22]
      height: 0.02
      thickness: 0.004
    pose: [0.52, 0.1, 0.01, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.4
    friction: 1.0
    rgba: [0.95, 0.95, 0.95, 1]
  - name: apple
    shape: {type: sphere, radius: 0.035}
    pose: [0.64, -0.16, 0.035, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.18
    friction: 1.0
    rgba: [0.75, 0.1, 0.1, 1]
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
targets: [orange]
context: [plate]
irrelevant: [apple]
descriptions:
  orange: an orange
  plate: a white plate
  apple: a red apple
relations:
- target: orange
  context: plate
  dimensions: [x, y, z]
success:
  type: all
  of:
  - {type: on_top, object: orange, support: plate, max_sink_m: 0.02}
  - type: max_force
    objects: [apple]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
