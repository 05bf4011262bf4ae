# The base navigator of the Semantically Grounded Navigator study, trained by imitation: an LSTM over
# the instruction encoding ("go to the kitchen"), the panorama pooled into left / front / right
# sectors and the previous action; no common-sense or semantic-grounding heads. For now this is
# also the default of `langnav train roomnav`, written out here; when the heads land the default
# becomes the full model and this preset stays the baseline row of the table.
#   langnav train roomnav --preset baseline --out RUN
train:
  batch_size: 64
  threads: 1
  stages:
    - {name: teacher, iterations: 600, feedback: teacher}
    - {name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5}
  eval_every: 300
  checkpoint_every: 300
task:
  action_space: panoramic
  max_steps: 20
model:
  word_dim: 32
  instruction_dim: 64
  visual_dim: 64
  prev_action_dim: 16
  hidden: 128
