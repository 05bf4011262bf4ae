# RTNet: the relation-wise transformer over the detector's object nodes and the heterogeneous zone
# graph (HZG), fused into the object-search actor-critic; the reference's reward (+5 on success, the
# goal's box area when it is the largest seen this episode, -0.01 otherwise); PPO whose every update
# adds the relation head's loss against the HZG (a "mixed" stage, weight 0.1).
#   langnav data hzg --out hzg.json
#   langnav train objectnav --preset rtnet --set model.hzg=hzg.json --out RUN
# The ablation's rows change one setting each: model.graph=none|gcn, model.attention=false,
# model.graph_source=cooccurrence, model.hzg_fraction=0.25|0.5|0.75 (scripts/reproduce_scene_graph.py).
task:
  inputs: goalseg
  detector: noisy
  reward: rtnet
  max_steps: 40
model:
  hidden: 128
  recurrent: lstm
  graph: rtnet
  layers: "1-1-4"      # encoder layers - decoder layers - heads (reference: 6-6-8, 3-3-4)
  graph_dim: 32
  pair_nodes: 4
train:
  threads: 1
  batch_size: 32       # panoramas per batch of the relation term
  optim: {lr: 2.5e-4, grad_clip: 0.5}
  select_metric: val_seen/SR
  stages:
    - name: ppo
      loop: mixed
      iterations: 0
      env_steps: 400000
      loss_weights: {relation: 0.1}
      ppo: {num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2, gamma: 0.99, gae_lambda: 0.95, clip: 0.2, entropy_coef: 0.01, value_coef: 0.5}
