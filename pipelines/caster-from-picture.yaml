# CASTER with a twin built from the picture: pipelines/caster.yaml plus a segmenter (objects found by
# the task's descriptions) and a twin builder (primitives fitted to the masked depth). The later
# stages see only the built scene; the evaluation worlds are the task file's (docs/twin-builders/primitives.md).
format: 1
name: caster-from-picture
seed: 0
task: banana_in_pan
num_videos: 20
transfer: {runs: 7, executions: 3, control_points: 12}
stages:
  simulator: {plugin: mujoco, sleep: true}
  segmenter: {plugin: colour_depth}
  twin_builder: {plugin: primitives}
  video_generator: {plugin: scripted, profile: typical, depth: monocular}
  validator: {plugin: predicate}
  tracker: {plugin: rigid_flow}
  feature_extractor: {plugin: caster}
  optimizer: {plugin: cem, population: 16, iterations: 4, init_std: 0.03}
