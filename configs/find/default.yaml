# The plan of `langnav train find` (langnav/tasks/find/train.py): every component of the "find my
# red mug" agent, and the end-to-end baseline, trained on the same houses with their tasks'
# defaults, five seeds, two runs at a time on one torch thread each; then the evaluation.
#   langnav train find --out runs/find
world: {houses: 60, seed: 0, priors: homes}   # the houses with anchored objects (issue 34): "the mug beside the coffee maker"
seeds: 5
jobs: 2
components:
  prior: {set: [train.threads=1]}
  roomnav: {set: [train.threads=1]}
  search: {preset: default}
  listener: {set: [train.threads=1]}
  verifier: {set: [train.threads=1]}
  e2e: {set: [train.threads=1]}     # langnav train find_policy: its env-step budget is the components' summed training time (docs/results/find.md)
evaluate: {episodes: 200, sessions: 20}
