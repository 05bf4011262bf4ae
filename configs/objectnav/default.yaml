# The default recipe of `langnav train objectnav`, written out: ExploreTillSeen reward, GoalSeg
# inputs from the noisy detector, a one-layer LSTM actor-critic of 128 (the reference: 2 x 512),
# PPO with GAE on 32 agents x 64 steps, 600,000 env steps.
#   langnav train objectnav --preset default --out RUN
task:
  inputs: goalseg
  detector: noisy
  reward: explore_till_seen   # slack -0.01, exploration_until_seen 25, goal_seen 3, progress_after_seen 1, success 10
  max_steps: 40
  seen_share: 0.03
  goal_seen_from: truth   # the reference: the goal-seen reward terms read the ground-truth goal segmentation
model:
  hidden: 128
  recurrent: lstm
train:
  threads: 1
  optim: {lr: 2.5e-4, grad_clip: 0.5}
  select_metric: val_seen/SR
  stages:
    - name: ppo
      loop: on_policy
      iterations: 0
      env_steps: 600000
      ppo: {num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2, gamma: 0.99, gae_lambda: 0.95, clip: 0.2, entropy_coef: 0.01, value_coef: 0.5}
