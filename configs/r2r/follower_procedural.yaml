# The defaults of `langnav train r2r` on the procedural houses, written out (teacher then student forcing).
train:
  batch_size: 64
  stages:
    - {name: teacher, iterations: 1500, feedback: teacher}
    - {name: student, iterations: 1500, feedback: student}
  eval_every: 500
  checkpoint_every: 500
model:
  action_space: panoramic
  hidden: 256
  prev_action_dim: 32
task:
  max_steps: 15
