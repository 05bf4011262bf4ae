# Real R2R, geometry-only features, fits in 45 minutes on 2 CPU cores:
#   langnav train r2r --preset fast --connectivity DIR --r2r-dir DIR --out RUN
# Teacher forcing with a cosine learning-rate decay; the time limit stops it (after a final
# evaluation) if the machine is slower than expected.
data:
  world: real
train:
  batch_size: 64
  stages:
    - {name: teacher, iterations: 10000, feedback: teacher}
  eval_every: 1000
  checkpoint_every: 500
  time_limit_min: 42
  optim: {lr: 0.001, schedule: cosine}
task:
  max_steps: 15
text:
  embeddings: glove
