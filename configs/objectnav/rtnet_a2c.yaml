# RTNet (as configs/objectnav/rtnet.yaml) trained with A2C, the synchronous form of the reference's
# A3C: one unclipped update per rollout of 32 agents x 16 steps, learning rate 7e-4.
#   langnav train objectnav --preset rtnet_a2c --set model.hzg=hzg.json --out RUN
task:
  inputs: goalseg
  detector: noisy
  reward: rtnet
  max_steps: 40
model:
  hidden: 128
  recurrent: lstm
  graph: rtnet
  layers: "1-1-4"
  graph_dim: 32
  pair_nodes: 4
train:
  threads: 1
  batch_size: 32
  optim: {lr: 7.0e-4, grad_clip: 0.5}
  select_metric: val_seen/SR
  eval_every: 100      # iterations of 512 env steps (PPO's are 2,048)
  checkpoint_every: 100
  stages:
    - name: a2c
      loop: mixed
      iterations: 0
      env_steps: 400000
      loss_weights: {relation: 0.1}
      ppo: {algo: a2c, num_envs: 32, rollout_steps: 16, gamma: 0.99, gae_lambda: 1.0, entropy_coef: 0.01, value_coef: 0.5}
