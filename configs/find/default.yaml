# The plan of `langnav train find` (langnav/tasks/find/train.py): every component of the "find my
# red mug" agent, and the end-to-end baseline, trained on the same houses, five seeds, two runs at
# a time on one torch thread each; the agent is evaluated (in two processes) before the baseline
# trains, then the baseline's row joins the table.
#   langnav train find --out runs/find
# The components train with their tasks' defaults but the listener, whose val accuracy is flat
# after 1,500 of its 3,000 iterations (0.972-0.977 at 1,500 and at 3,000 over five seeds).
world: {houses: 60, seed: 0, priors: homes}   # the houses with anchored objects (issue 34): "the mug beside the coffee maker"
seeds: 5
jobs: 2
components:
  prior: {set: [train.threads=1]}
  roomnav: {set: [train.threads=1]}
  search: {preset: default}
  listener: {set: [train.threads=1, "train.stages=[{name: listener, loop: supervised, iterations: 1500}]"]}
  verifier: {set: [train.threads=1]}
  e2e: {set: [train.threads=1]}     # langnav train find_policy: its budget is about the components' summed training time (docs/results/find.md)
evaluate: {episodes: 200, sessions: 20}
