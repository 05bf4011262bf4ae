# The baseline navigator in the low-level action space (turn / look / forward / stop): a move
# usually needs a turn or two first, so episodes get three times the panoramic step limit.
#   langnav train roomnav --preset low_level --out RUN
task:
  action_space: low_level
  max_steps: 60
