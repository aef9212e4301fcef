# STACK on the mug tree (docs/planning.md): 20 scripted demonstrations recorded in the twin, a
# DP3-style sampler and effect model learned per skill, then 10 fixed trial layouts per variant
# planned with enumerate + stack_dfs + ompl and judged in the twin. About 23 min on 2 cores
# (learning takes most); `--resume` keeps what is done. Baselines and ablations are --set away:
#   BLADE:            --set bench.method=blade --set stages.planner.plugin=greedy --set stages.skeleton_proposer.plugin=pddl
#   w/o effect model: --set bench.method=stack_no_effects --set stages.planner.use_effects=false
format: 1
pipeline: stack
name: stack-mugtree
domain: mug_tree
demos: {seeds: 0-19, variant: sc}
skills:
  horizon: 32
  temporal_segmenter: contact
  segmenter: colour_depth
  sampler: {plugin: dp3_diffusion}
  effect_model: {plugin: dp3_diffusion}
bench: {method: stack, variants: [sc, gc, lh], seeds: 5000-5009, videos: 1}
stages:
  planner: {plugin: stack_dfs}
  skeleton_proposer: {plugin: enumerate}
  transit_planner: {plugin: ompl}
  simulator: {plugin: mujoco}
