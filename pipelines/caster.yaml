# CASTER: task features across all retained videos, weighted by how much the videos agree,
# matched by video-seeded CEM in the MuJoCo twin under force and joint-limit constraints.
# pipelines/retarget.yaml, mimic.yaml and caster.yaml differ only in plugin choices (docs/baselines.md).
format: 1
name: caster
seed: 0
task: banana_in_pan
num_videos: 20
transfer: {runs: 7, executions: 3, control_points: 12}
stages:
  simulator: {plugin: mujoco, sleep: true}   # resting bodies sleep: 3-6x faster rollouts (docs/simulators/mujoco.md)
  video_generator: {plugin: scripted, profile: typical, depth: monocular}   # a monocular depth estimate, as a deployment has (docs/video-models.md)
  validator: {plugin: predicate}
  tracker: {plugin: rigid_flow}
  feature_extractor: {plugin: caster}
  optimizer: {plugin: cem, population: 16, iterations: 4, init_std: 0.03}   # a local search around the video seed; the budget: docs/bench.md, "Choosing the CEM budget"
