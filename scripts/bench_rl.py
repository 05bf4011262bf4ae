"""On-policy training throughput: the trainer's PPO on PointNav and object search, against
stable-baselines3's PPO on ``langnav/GraphNav-v0``, measured in the same run.

For each task, with its default recipe (``train.stages[0].ppo``: envs, rollout steps, epochs,
minibatches) unless ``--envs`` / ``--rollout-steps`` change it, the figures are those the trainer
logs for each iteration of a real run (``Trainer.fit`` on a temporary run folder, stopped after
``--warmup`` + ``--iterations`` iterations, before any evaluation; ``--set [TASK:]KEY=VALUE``
changes a setting of every task or of one):

* ``<task>_collect_steps_per_s`` — env steps / seconds of the collects;
* ``<task>_train_steps_per_s`` — env steps / seconds of collect + update (GAE, the PPO epochs);
* ``<task>_update_mflop_per_env_step`` — the update's floating-point work per env step (one
  forward and backward of the policy over a rollout, counted by ``torch.utils.flop_counter``,
  times the epochs), and ``<task>_update_bound_steps_per_s``: the env steps per second at which
  the update alone would keep the machine's matrix units busy (``gemm_gflop_s``: a large float32
  matrix product measured in this run with the same threads). No implementation of the same
  recipe can train faster than that bound on this machine.

``sb3_collect_steps_per_s`` / ``sb3_train_steps_per_s``: stable-baselines3's PPO
(``MultiInputPolicy``, its default 64 × 64 MLP, no recurrence) on ``langnav/GraphNav-v0`` in
PointNav's houses, with PointNav's recipe (32 envs in a ``DummyVecEnv``, 32 steps, 4 epochs, 2
minibatches), timed with its callbacks; ``<task>_vs_sb3`` is ours / theirs (collect + update).
stable-baselines3 is an optional dependency of this benchmark only (``pip install
stable-baselines3``); without it those figures are absent and ``sb3`` says why.

Targets (issue 35): object search collect + update ≥ 10,000 env-steps/s on 2 cores, ≥ 10× SB3.

    python scripts/bench_rl.py --threads 2 --json bench_rl.json
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchutil import report  # noqa: E402  (scripts/ is on sys.path when run as a script)

TASKS = ("pointnav", "objectnav")


class _Enough(Exception):
    """Raised by the timing callback to end a run before its evaluations."""


def _task(name: str, args):
    """The task ``name`` with its default config, the PPO recipe changed only where asked."""
    from langnav.tasks.base import get_task

    from langnav.config import apply_overrides, parse_set

    cls = get_task(name)
    sets = []
    for kv in args.sets:  # KEY=VALUE for every task, TASK:KEY=VALUE for one
        scope, _, rest = kv.partition(":") if ":" in kv.split("=", 1)[0] else ("", "", kv)
        if scope in ("", name):
            sets.append(rest)
    cfg = apply_overrides(cls.config_class(), parse_set(sets), source="--set") if sets else cls.config_class()
    stage = cfg.train.stages[0]
    if args.envs:
        stage.ppo.num_envs = args.envs
    if args.rollout_steps:
        stage.ppo.rollout_steps = args.rollout_steps
    cfg.train.threads = args.threads
    cfg.train.eval_every = cfg.train.checkpoint_every = 10**6  # the run is stopped before either
    cfg.train.log_every = 10**6
    cfg.train.report = False
    return cls(cfg)


def trainer_rates(name: str, args) -> dict[str, float]:
    """The trainer's own per-iteration figures of ``--iterations`` iterations after ``--warmup``."""
    import torch

    from langnav.training.callbacks import Callback
    from langnav.training.trainer import Trainer

    task = _task(name, args)
    rows: list[dict] = []
    need = args.warmup + args.iterations

    class Timing(Callback):
        def on_iteration(self, step) -> None:
            rows.append(dict(step.row))
            if len(rows) >= need:
                raise _Enough

    p = task.config.train.stages[0].ppo
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(task, Path(tmp) / "run", command=["bench_rl"], callbacks=[Timing()])
        try:
            trainer.fit()
        except _Enough:
            pass
    kept = rows[args.warmup:]
    steps = np.array([r["env_steps"] for r in rows], float)
    per_it = np.diff(np.concatenate([[0.0], steps]))[args.warmup:]
    collect_s = sum(n / r["collect_steps_per_s"] for n, r in zip(per_it, kept))
    train_s = sum(n / r["train_steps_per_s"] for n, r in zip(per_it, kept))
    flops = update_flops(task, p)
    out = {
        f"{name}_recipe": f"{p.num_envs} envs x {p.rollout_steps} steps, {p.epochs} epochs x {p.minibatches} minibatches, {task.config.model.recurrent} {task.config.model.hidden}",
        f"{name}_collect_steps_per_s": float(per_it.sum() / collect_s),
        f"{name}_train_steps_per_s": float(per_it.sum() / train_s),
        f"{name}_update_mflop_per_env_step": flops / 1e6,
    }
    torch.set_num_threads(args.threads)
    return out


def update_flops(task, p) -> float:
    """Floating-point operations of the PPO update per env step: one forward and backward of the
    policy over a collected rollout, per decision, times the epochs."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from langnav.tasks.actor_critic import compute_gae, ppo_terms

    model = task.build_model()
    with torch.no_grad():
        rollout = task.collect(model, p.rollout_steps, np.random.default_rng(0), envs=p.num_envs)
    compute_gae(rollout, p.gamma, p.gae_lambda)
    with FlopCounterMode(display=False) as counter:
        log_prob, value, entropy = task.evaluate_actions(model, rollout)
        terms, _ = ppo_terms(rollout, log_prob, value, entropy, p)
        sum(terms.values()).backward()
    return counter.get_total_flops() / rollout.env_steps * (1 if p.algo == "a2c" else p.epochs)


def gemm_gflop_s(seconds: float = 1.0) -> float:
    """float32 matrix-product rate of this machine at the current torch threads (4096 × 384 × 512,
    the shape of an update's largest products)."""
    import torch

    a, b = torch.randn(4096, 384), torch.randn(384, 512)
    for _ in range(5):
        a @ b
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        n += 1
    return 2 * 4096 * 384 * 512 * n / (time.perf_counter() - t0) / 1e9


def sb3_rates(args) -> dict[str, float | str]:
    """stable-baselines3's PPO, and sb3-contrib's RecurrentPPO, on ``langnav/GraphNav-v0`` in
    PointNav's houses (module docstring)."""
    try:
        import stable_baselines3
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError:
        return {"sb3": "not measured: stable-baselines3 is not installed (pip install stable-baselines3)"}
    import langnav  # noqa: F401  (registers the env)

    task = _task("pointnav", args)
    task.setup(None)
    vec = make_vec_env("langnav/GraphNav-v0", n_envs=SB3_ENVS, seed=0, env_kwargs={"world": task.world})
    common = {"n_steps": SB3_STEPS, "batch_size": SB3_ENVS * SB3_STEPS // 2, "n_epochs": 4, "learning_rate": 2.5e-4, "device": "cpu", "seed": 0, "verbose": 0}
    recipe = f"{SB3_ENVS} envs (DummyVecEnv) x {SB3_STEPS} steps, 4 epochs x 2 minibatches"
    out: dict[str, float | str] = {"sb3": f"stable-baselines3 {stable_baselines3.__version__} PPO, MultiInputPolicy (64 x 64 MLPs, no recurrence), {recipe}"}
    out.update(_sb3_time(PPO("MultiInputPolicy", vec, **common), args, "sb3"))
    try:
        import sb3_contrib
        from sb3_contrib import RecurrentPPO
    except ImportError:
        out["sb3_recurrent"] = "not measured: sb3-contrib is not installed (pip install sb3-contrib)"
        return out
    # The policy closest to ours: one LSTM of 128 shared by actor and critic, a 128 layer in each head.
    kwargs = {"lstm_hidden_size": 128, "shared_lstm": True, "enable_critic_lstm": False, "net_arch": {"pi": [128], "vf": [128]}}
    out["sb3_recurrent"] = f"sb3-contrib {sb3_contrib.__version__} RecurrentPPO, MultiInputLstmPolicy (one LSTM of 128 shared, 128 heads), {recipe}"
    out.update(_sb3_time(RecurrentPPO("MultiInputLstmPolicy", vec, policy_kwargs=kwargs, **common), args, "sb3_recurrent"))
    return out


SB3_ENVS, SB3_STEPS = 32, 32
"""stable-baselines3's rollout: PointNav's recipe (``ppo.num_envs``, ``ppo.rollout_steps``)."""


def _sb3_time(model, args, key: str) -> dict[str, float]:
    """Collect and collect + update env-steps/s of a stable-baselines3 model's ``learn``, timed
    with its rollout callbacks after ``--warmup`` rollouts."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)  # the same threads as ours

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.collect = 0.0

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.collect += time.perf_counter() - self._t0

        def _on_step(self) -> bool:
            return True

    per = SB3_ENVS * SB3_STEPS
    if args.warmup:
        model.learn(per * args.warmup)
    clock = Clock()
    t0 = time.perf_counter()
    model.learn(per * args.sb3_rollouts, callback=clock, reset_num_timesteps=False)
    total = time.perf_counter() - t0
    n = per * args.sb3_rollouts
    return {f"{key}_collect_steps_per_s": n / clock.collect, f"{key}_train_steps_per_s": n / total}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS), help=f"comma-separated, of {', '.join(TASKS)}")
    parser.add_argument("--iterations", type=int, default=8, help="measured trainer iterations per task (default 8)")
    parser.add_argument("--warmup", type=int, default=2, help="iterations (and SB3 rollouts) before the clock starts (default 2)")
    parser.add_argument("--sb3-rollouts", type=int, default=8, help="measured SB3 rollouts + updates (default 8)")
    parser.add_argument("--no-sb3", action="store_true", help="skip the stable-baselines3 baseline")
    parser.add_argument("--threads", type=int, default=2, help="torch threads of every measurement (default 2: both cores)")
    parser.add_argument("--envs", type=int, default=0, help="override every task's ppo.num_envs (0: its recipe)")
    parser.add_argument("--rollout-steps", type=int, default=0, help="override every task's ppo.rollout_steps (0: its recipe)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="[TASK:]KEY=VALUE",
                        help="a config setting of every task, or of one (pointnav:world.houses=8); repeatable")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    for flag, value, hi in (("--iterations", args.iterations, 1000), ("--warmup", args.warmup, 100), ("--sb3-rollouts", args.sb3_rollouts, 1000),
                            ("--threads", args.threads, 256), ("--envs", args.envs, 4096), ("--rollout-steps", args.rollout_steps, 4096)):
        if not 0 <= value <= hi or (flag in ("--iterations", "--sb3-rollouts", "--threads") and value < 1):
            parser.error(f"{flag} {value} is out of range")
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    unknown = sorted(set(tasks) - set(TASKS))
    if unknown or not tasks:
        parser.error(f"--tasks: unknown {', '.join(unknown) or '(none given)'}; choose from {', '.join(TASKS)}")
    import torch

    os.environ.setdefault("TQDM_DISABLE", "1")
    torch.set_num_threads(args.threads)
    figures: dict[str, object] = {"threads": args.threads, "cores": os.cpu_count(), "torch": torch.__version__}
    figures["gemm_gflop_s"] = gemm_gflop_s()
    sb3 = {} if args.no_sb3 else sb3_rates(args)
    for name in tasks:
        figures.update(trainer_rates(name, args))
        figures[f"{name}_update_bound_steps_per_s"] = figures["gemm_gflop_s"] * 1e3 / figures[f"{name}_update_mflop_per_env_step"]
    figures.update(sb3)
    for base in ("sb3", "sb3_recurrent"):
        if f"{base}_train_steps_per_s" in figures:
            for name in tasks:
                figures[f"{name}_vs_{base}"] = figures[f"{name}_train_steps_per_s"] / figures[f"{base}_train_steps_per_s"]
    if "objectnav" in tasks:
        figures["target_objectnav_10k"] = figures["objectnav_train_steps_per_s"] >= 10_000
        if "objectnav_vs_sb3" in figures:
            figures["target_objectnav_10x_sb3"] = figures["objectnav_vs_sb3"] >= 10
    report(figures, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
