# The second-generation follower on real R2R, geometry only (issue 17; the recipe and its ablation
# in docs/results/r2r-real.md, whose figures are retired until re-run under the protocol):
#   langnav train r2r --preset v2 --connectivity DIR --r2r-dir DIR --out RUN
# The fast recipe's data, embeddings and step limit, then: teacher forcing, followed by imitation +
# reinforcement (teacher-forced cross-entropy at weight 0.2 plus advantage actor-critic on sampled
# rollouts, as R2R-EnvDrop, with a cost of 0.2 per metre walked so that long jumps on the map do not
# pay), the progress-monitor loss, the global action space over the explored
# graph, and a weight average that is what is evaluated and saved. Rollouts run the follower on the
# agents still acting only. One torch thread, 55-minute limit.
world:
  source: real
train:
  batch_size: 64
  threads: 1
  stages:
    - {name: teacher, iterations: 2000, feedback: teacher}
    - {name: il_rl, iterations: 4500, feedback: il_rl, loss_weights: {imitation: 0.2}, ppo: {gamma: 0.9, entropy_coef: 0.01}}
  eval_every: 1000
  checkpoint_every: 500
  time_limit_min: 55
  optim: {lr: 0.001, schedule: cosine, ema: 0.999}
model:
  progress_monitor: true
  graph_map: true
task:
  max_steps: 15
  active_only: true
  walk_penalty: 0.2
text:
  embeddings: glove
