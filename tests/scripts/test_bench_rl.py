"""scripts/bench_rl.py: the trainer's own on-policy throughput figures, the update's work per env
step and the bound it sets, for each task asked; bad flags refused."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from tests.helpers.paths import REPO
from tests.helpers.tiny import OBJECTNAV

_SPEC = importlib.util.spec_from_file_location("bench_rl", REPO / "scripts" / "bench_rl.py")
sys.path.insert(0, str(REPO / "scripts"))
bench_rl = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = bench_rl
_SPEC.loader.exec_module(bench_rl)


def test_throughput_figures_of_a_small_object_search(tmp_path: Path) -> None:
    sets = [x for kv in OBJECTNAV for x in ("--set", f"objectnav:{kv}")]
    out = tmp_path / "bench.json"
    assert bench_rl.main(["--tasks", "objectnav", *sets, "--set", "objectnav:train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 100000, ppo: {num_envs: 4, rollout_steps: 8}}]",
                          "--iterations", "2", "--warmup", "1", "--threads", "1", "--no-sb3", "--json", str(out)]) == 0
    body = json.loads(out.read_text())
    assert body["objectnav_recipe"].startswith("4 envs x 8 steps, 4 epochs x 2 minibatches, lstm 16")
    assert body["objectnav_train_steps_per_s"] > 0 and body["objectnav_collect_steps_per_s"] > body["objectnav_train_steps_per_s"]
    assert body["objectnav_update_mflop_per_env_step"] > 0
    bound = body["gemm_gflop_s"] * 1e3 / body["objectnav_update_mflop_per_env_step"]
    assert body["objectnav_update_bound_steps_per_s"] == pytest.approx(bound, rel=1e-3)
    assert body["target_objectnav_10k"] is (body["objectnav_train_steps_per_s"] >= 10_000)
    assert not any(k.startswith("sb3") for k in body)  # --no-sb3


@pytest.mark.parametrize("flags", [["--tasks", "r2r"], ["--iterations", "0"], ["--threads", "0"], ["--envs", "5000"]])
def test_bad_flags_are_refused(flags, capsys) -> None:
    with pytest.raises(SystemExit) as err:
        bench_rl.main(flags)
    assert err.value.code == 2 and "error" in capsys.readouterr().err
