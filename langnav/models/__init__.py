"""Models: plain ``torch.nn.Module``s that never touch the environment or the trainer."""
