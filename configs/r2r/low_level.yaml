# The low-level action space of Anderson et al. (turn / look / forward / stop); episodes are longer.
model:
  action_space: low_level
task:
  max_steps: 40
