"""``train.device``: resolving it, the model boundary that carries CPU batches to the device, and
training on ``cpu`` / ``auto`` (the CUDA path runs where torch sees a GPU and skips elsewhere)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch
from torch import nn

from langnav.checkpoints import read_checkpoint
from langnav.cli.main import main
from langnav.config import validate
from langnav.errors import LangnavError
from langnav.tasks.stages import TrainConfig
from langnav.training.devices import OnDevice, move, place, process_group_backend, resolve_device, unwrap
from tests.plugins import toy_task  # noqa: F401  (registers "toy")

CUDA = torch.cuda.is_available()


def test_device_settings_resolve_and_bad_ones_name_the_choices(monkeypatch):
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == (torch.device("cuda", 0) if CUDA else torch.device("cpu"))
    for bad in ("gpu", "cuda:x", "CPU", ""):
        with pytest.raises(LangnavError, match="auto, cpu, cuda, cuda:N"):
            resolve_device(bad)
        with pytest.raises(LangnavError, match="device"):
            validate(TrainConfig(device=bad))
    assert process_group_backend(torch.device("cpu")) == "gloo" and process_group_backend(torch.device("cuda", 0)) == "nccl"
    if not CUDA:
        monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
        for spec in ("cuda", "cuda:1"):
            with pytest.raises(LangnavError, match=f"train.device {spec}: torch sees no CUDA device"):
                resolve_device(spec)


@dataclass
class Out:
    logits: torch.Tensor
    hidden: tuple[torch.Tensor, torch.Tensor]


class Net(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.lin = nn.Linear(3, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lin(x)

    def step(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]) -> Out:
        assert x.device == self.lin.weight.device and state[0].device == self.lin.weight.device  # the inputs came to the weights
        return Out(self.lin(x), (state[0] + 1, state[1]))


def test_the_model_boundary_moves_inputs_in_and_results_out_and_keeps_the_gradients():
    torch.manual_seed(0)
    net = Net()
    device = torch.device("cuda", 0) if CUDA else torch.device("cpu")
    wrapped = OnDevice(net.to(device), device)  # on the CPU only a test forces the wrapper
    x = torch.randn(4, 3)
    out = wrapped.step(x, (torch.zeros(4, 2), torch.ones(4, 2)))
    assert isinstance(out, Out) and out.logits.device.type == "cpu" and out.hidden[0].device.type == "cpu"
    out.logits.sum().backward()
    assert net.lin.weight.grad is not None and net.lin.weight.grad.device == device
    assert wrapped.eval() is wrapped and not net.training and wrapped.training is False  # methods returning the model return the wrapper
    assert set(wrapped.state_dict()) == set(net.state_dict()) and all(v.device.type == "cpu" for v in wrapped.state_dict().values())
    assert list(wrapped.parameters()) == list(net.parameters())  # the optimiser sees the device weights
    assert unwrap(wrapped) is net and unwrap(net) is net
    assert wrapped(x).device.type == "cpu"
    assert place(net, torch.device("cpu")) is net  # CPU runs are not wrapped at all


def test_move_reaches_through_containers():
    t = torch.zeros(2, dtype=torch.float64)
    moved = move({"a": [t, (t, 1)], "b": Out(t, (t, t)), "c": "text"}, torch.device("cpu"))
    assert moved["a"][1][1] == 1 and moved["c"] == "text" and torch.equal(moved["b"].hidden[0], t)


def test_cpu_and_auto_train_the_same_weights_as_before(tmp_path):
    weights = {}
    for device in (None, "cpu", "auto"):
        run = tmp_path / str(device)
        sets = ["--set", "train.log_every=10"] + (["--set", f"train.device={device}"] if device else [])
        assert main(["train", "toy", "--out", str(run), *sets]) == 0
        weights[device] = read_checkpoint(run / "checkpoints" / "last.pt")["model"]
    if CUDA:
        pytest.skip("auto is the GPU here: checked by the CUDA test")
    for device in ("cpu", "auto"):
        assert weights[device].keys() == weights[None].keys()
        assert all(torch.equal(weights[device][k], weights[None][k]) for k in weights[None])


@pytest.mark.skipif(not CUDA, reason="no CUDA device here (torch.cuda.is_available() is false)")
def test_a_follower_trains_on_the_gpu_and_its_checkpoint_loads_on_the_cpu(tmp_path):
    run = tmp_path / "gpu"
    stages = "train.stages=[{name: teacher, iterations: 4, feedback: teacher}, {name: mix, iterations: 4, feedback: mix}]"
    assert main(["train", "r2r", "--out", str(run), "--set", stages, "--set", "train.device=cuda", "--set", "train.eval_every=4",
                 "--set", "train.checkpoint_every=4", "--set", "train.batch_size=8"]) == 0
    ckpt = read_checkpoint(run / "checkpoints" / "best.pt")
    assert all(v.device.type == "cpu" for v in ckpt["model"].values())
    from langnav.tasks.r2r.task import R2RFollowerTask

    task, model = R2RFollowerTask.from_checkpoint(run / "checkpoints" / "best.pt")
    assert next(model.parameters()).device.type == "cpu"
