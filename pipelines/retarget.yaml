# Retarget (RIGVid-like): one video per run, its target-object trajectory replayed through a grasp;
# no optimization and no physics check (the replay optimizer evaluates but never filters).
# pipelines/retarget.yaml, mimic.yaml and caster.yaml differ only in plugin choices (docs/baselines.md).
format: 1
name: retarget
seed: 0
task: banana_in_pan
num_videos: 20
transfer: {runs: 7, executions: 3, control_points: 12}
stages:
  simulator: {plugin: mujoco, sleep: true}   # resting bodies sleep: 3-6x faster rollouts (docs/simulators/mujoco.md)
  video_generator: {plugin: scripted, profile: typical, depth: monocular}   # a monocular depth estimate, as a deployment has (docs/video-models.md)
  validator: {plugin: predicate}
  tracker: {plugin: rigid_flow}
  feature_extractor: {plugin: mimic}
  optimizer: {plugin: replay}
