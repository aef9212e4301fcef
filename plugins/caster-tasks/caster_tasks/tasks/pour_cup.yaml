format: 1
name: pour_cup
prompt: pour the water from the cup into the bowl
scene:
  table:
    size: [1.2, 0.8]
    center: [0.5, 0.0]
    height: 0.0
    friction: 1.0
  objects:
  - name: cup
    shape: {type: bucket, radius_top: 0.033, radius_bottom: 0.029, height: 0.09, thickness: 0.003, segments: 16}
    pose: [0.5, -0.12, 0.045, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.15
    friction: 1.0
    rgba: [0.85, 0.3, 0.25, 1]
  - name: bowl
    shape: {type: bowl, radius: 0.09, height: 0.06, thickness: 0.01, segments: 16}
    pose: [0.5, 0.12, 0.03, 1.0, 0.0, 0.0, 0.0]
    mass_kg: 0.4
    friction: 1.0
    rgba: [0.95, 0.95, 0.92, 1]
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
    count: 8
    radius: 0.01
    mass_kg: 0.0042
    friction: 0.0
    rgba: [0.25, 0.5, 0.95, 1.0]
    inside: cup
    gap_m: 0.0005
targets: [cup]
context: [bowl]
irrelevant: []
descriptions:
  cup: a red cup
  bowl: a white bowl
  water: blue water
relations:
- target: cup
  context: bowl
  dimensions: [x, y, z, rotation]
success: {type: poured_fraction, group: water, vessel: bowl, min_fraction: 0.5}
constraints: {max_force_n: 20.0, joint_limits: true}
clock: {num_frames: 169, fps: 24.0}
horizon_s: 6.0
