# DD-PPO over two ranks on 2 CPU cores, the same global batch as the default's one process:
#   torchrun --nproc_per_node 2 -m langnav train objectnav --preset ddp --out RUN
# 16 agents x 64 steps per rank and iteration (32 in all), gradients averaged over the ranks; a
# rank stops collecting once half the ranks have finished their rollout (straggler preemption).
train:
  threads: 1
  stages:
    - name: ppo
      loop: on_policy
      iterations: 0
      env_steps: 600000
      ppo: {num_envs: 16, rollout_steps: 64, epochs: 4, minibatches: 2, preempt: true, sync_fraction: 0.5}
