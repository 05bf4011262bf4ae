# The defaults of `langnav train r2r` on the procedural houses, written out: teacher forcing, then
# mixed feedback (follow the teacher or a sample of the policy with probability 1/2 at each step).
train:
  batch_size: 64
  stages:
    - {name: teacher, iterations: 1200, feedback: teacher}
    - {name: mix, iterations: 1200, feedback: mix, teacher_prob: 0.5}
  eval_every: 600
  checkpoint_every: 600
model:
  action_space: panoramic
  hidden: 256
  prev_action_dim: 32
