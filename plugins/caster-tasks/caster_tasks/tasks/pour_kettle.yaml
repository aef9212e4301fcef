format: 1
name: pour_kettle
prompt: pour water from the kettle into the mug
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: kettle
    shape: {type: bucket, radius_top: 0.031, radius_bottom: 0.034, height: 0.12, thickness: 0.003, segments: 16}
    pose: [0.48, -0.12, 0.06, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.35
    friction: 1.0
    rgba: [0.75, 0.77, 0.8, 1]
  - name: mug
    shape: {type: bucket, radius_top: 0.05, radius_bottom: 0.045, height: 0.09, thickness: 0.004, segments: 16}
    pose: [0.48, 0.1, 0.045, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.3
    friction: 1.0
    rgba: [0.2, 0.35, 0.7, 1]
  - name: sugar_box
    shape:
      type: box
      size: [0.05, 0.09, 0.12]
    pose: [0.65, -0.02, 0.06, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.3
    friction: 1.0
    rgba: [0.95, 0.95, 0.95, 1]
    texture:
      type: stripes
      colors:
      - [0.95, 0.95, 0.95, 1]
      - [0.2, 0.5, 0.85, 1]
      period_m: 0.02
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
  particles:
  - name: water
    count: 10
    radius: 0.011
    mass_kg: 0.0056
    friction: 0.0
    rgba: [0.25, 0.5, 0.95, 1.0]
    inside: kettle
    gap_m: 0.0005
targets: [kettle]
context: [mug]
irrelevant: [sugar_box]
descriptions:
  kettle: a silver kettle
  mug: a blue mug
  sugar_box: a white and blue striped box
  water: blue water
relations:
- target: kettle
  context: mug
  dimensions: [x, y, z, rotation]
success:
  type: all
  of:
  - {type: poured_fraction, group: water, vessel: mug, min_fraction: 0.5}
  - type: max_force
    objects: [sugar_box]
    limit_n: 20.0
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
