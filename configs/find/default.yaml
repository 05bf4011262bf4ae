# The plan of `langnav train find` (langnav/tasks/find/train.py): every component of the "find my
# red mug" agent trained on the same houses with its task's defaults, one seed, then evaluated.
#   langnav train find --out runs/find
world: {houses: 60, seed: 0, priors: homes}   # the houses with anchored objects (issue 34): "the mug beside the coffee maker"
seeds: 1
components:
  prior: {set: [train.threads=1]}
  roomnav: {set: [train.threads=1]}
  search: {preset: default}
  listener: {set: [train.threads=1]}
  verifier: {set: [train.threads=1]}
evaluate: {episodes: 200, sessions: 20}
