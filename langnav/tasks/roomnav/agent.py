"""The RoomNav navigator as an agent of the episodic runner (:mod:`langnav.tasks.runner`), shared by
training, evaluation, self-supervised imitation and the REPL."""

from __future__ import annotations

import numpy as np
import torch

from langnav.models.outputs import StepOutput
from langnav.models.roomnav import RoomNavigator
from langnav.tasks.kit.model_inputs import follower_inputs
from langnav.world.geometry import VIEW_HEADINGS, wrap_angle


class NavigatorAgent:
    """The navigator as a runner agent: instructions encoded once, the room-sequence plan decoded
    at the first step (and, with ``plan_targets``, CP_RS's teacher-forced logits for its loss),
    LSTM state and previous action kept.

    ``re_noise`` adds Gaussian noise of that standard deviation to what the room recognizer sees
    (drawn from ``generator``), the perception noise of self-supervised imitation."""

    def __init__(
        self,
        model: RoomNavigator,
        tokens: np.ndarray,
        lengths: np.ndarray,
        *,
        visited: bool = True,
        plan_targets: torch.Tensor | None = None,
        re_noise: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> None:
        self.model = model
        tokens_t, lengths_t = torch.from_numpy(tokens), torch.from_numpy(lengths)
        self.instruction = model.encode(tokens_t[:, : int(lengths_t.max())], lengths_t)
        self.state = model.initial_state(len(lengths))
        self.prev = model.start_action(len(lengths))
        self.rows = torch.arange(len(lengths))
        self.visited = visited
        self.plan_targets = plan_targets
        self.plan: tuple[torch.Tensor, torch.Tensor] | None = None
        self.plan_logits: torch.Tensor | None = None
        """CP_RS's logits (B, L, T + 1) once the plan is made."""
        self.re_noise = re_noise
        self.generator = generator

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> StepOutput:
        """Logits of this step (every agent's; ``active`` is not used)."""
        pano, _, cand, mask = follower_inputs(obs, visited=self.visited)
        rel = torch.from_numpy(wrap_angle(VIEW_HEADINGS[None, :] - obs["heading"][:, None]).astype(np.float32))
        if self.model.decoder is not None and self.plan is None:
            # the navigator attends over the greedy decoding, as it will at evaluation; the
            # teacher-forced pass on the true sequence is only what CP_RS's loss reads
            states, logits, plan_mask = self.model.plan(self.instruction, pano, rel)
            self.plan, self.plan_logits = (states, plan_mask), logits
            if self.plan_targets is not None:
                self.plan_logits = self.model.plan(self.instruction, pano, rel, self.plan_targets)[1]
        re_pano = None
        if self.re_noise > 0 and self.model.recognizer is not None:
            re_pano = pano + self.re_noise * torch.randn(pano.shape, generator=self.generator)
        return self.model.step(self.instruction, self.state, self.prev, pano, rel, cand, mask, plan=self.plan, re_panorama=re_pano)

    def advance(self, out: StepOutput, actions: np.ndarray) -> None:
        """Keep the new state; the chosen action becomes the previous-action input."""
        self.state = out.hidden
        a_t = torch.from_numpy(np.maximum(actions, 0))
        options = out.extras["options"]
        self.prev = options[self.rows, a_t] if options.numel() else a_t
