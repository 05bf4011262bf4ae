# Real R2R, geometry-only features, fits in 45 minutes on 2 CPU cores:
#   langnav train r2r --preset fast --connectivity DIR --r2r-dir DIR --out RUN
# Teacher forcing, then mixed feedback (teacher or a sample of the policy with probability 1/2 per
# step); the time limit stops training (after a final evaluation) on a slower machine.
data:
  world: real
train:
  batch_size: 64
  stages:
    - {name: teacher, iterations: 2000, feedback: teacher}
    - {name: mix, iterations: 5000, feedback: mix, teacher_prob: 0.5}
  eval_every: 1000
  checkpoint_every: 500
  time_limit_min: 40
  optim: {lr: 0.001}
task:
  max_steps: 15
text:
  embeddings: glove
