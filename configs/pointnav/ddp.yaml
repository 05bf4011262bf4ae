# DD-PPO over two ranks on 2 CPU cores, the same global batch as the single-process default:
#   torchrun --nproc_per_node 2 -m langnav train pointnav --preset ddp --out RUN
# 16 envs x 32 steps per rank and iteration (32 envs in all, as the default's one process), the
# gradients averaged over ranks; a rank stops collecting once half the ranks have finished their
# rollout (straggler preemption, Wijmans et al. 2020; their 0.6 of 2 ranks rounds up to both, so
# it would never preempt anything here).
train:
  threads: 1
  stages:
    - name: ppo
      loop: on_policy
      iterations: 0
      env_steps: 400000
      ppo: {num_envs: 16, rollout_steps: 32, preempt: true, sync_fraction: 0.5}
