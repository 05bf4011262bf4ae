"""Room-to-Room instruction following: episodes, results files, baselines and evaluation."""
