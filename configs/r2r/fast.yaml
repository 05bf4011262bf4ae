# Real R2R, geometry-only features, fits in 45 minutes on 2 CPU cores:
#   langnav train r2r --preset fast --connectivity DIR --r2r-dir DIR --out RUN
# Teacher forcing, then mixed feedback (teacher or a sample of the policy with probability 1/2 per
# step), with a cosine learning-rate decay over both stages; the time limit stops training (after a
# final evaluation) on a slower machine. One torch thread: on 2 cores the small LSTM runs as fast with
# one thread as with two, and a second job can use the other core.
world:
  source: real
train:
  batch_size: 64
  threads: 1
  stages:
    - {name: teacher, iterations: 2000, feedback: teacher}
    - {name: mix, iterations: 6000, feedback: mix, teacher_prob: 0.5}
  eval_every: 1000
  checkpoint_every: 500
  time_limit_min: 40
  optim: {lr: 0.001, schedule: cosine}
task:
  max_steps: 15
text:
  embeddings: glove
