# THDA: pre-train on objects of new categories inserted into the training houses (1-5 categories
# per layout, up to 3 copies each, 32 layouts per house), then fine-tune on the houses' own
# objects; the same 600,000 env steps in all as the default. The same as `--thda`.
# checkpoints/stage_0_thda.pt is the pre-trained-only model (the "zero-shot" row).
#   langnav train objectnav --preset thda --out RUN
thda:
  layouts_per_house: 32
  min_categories: 1
  max_categories: 5
  max_copies: 3
  episodes: 4000
train:
  stages:
    - name: thda
      loop: on_policy
      data: thda
      iterations: 0
      env_steps: 300000
      ppo: {num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2}
    - name: finetune
      loop: on_policy
      data: train
      iterations: 0
      env_steps: 300000
      ppo: {num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2}
