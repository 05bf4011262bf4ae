# The full navigator (the default heads) in the low-level action space (turn / look / forward /
# stop): a move usually needs a turn or two first, so episodes get three times the panoramic step
# limit. Combine with another preset's heads through --config, e.g. the baseline's:
#   langnav train roomnav --preset low_level --out RUN
#   langnav train roomnav --preset baseline --config configs/roomnav/low_level.yaml --out RUN
task:
  action_space: low_level
  max_steps: 60
