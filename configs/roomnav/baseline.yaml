# The base navigator of the Semantically Grounded Navigator study, trained by imitation: an LSTM over
# the instruction encoding ("go to the kitchen"), the panorama pooled into left / front / right
# sectors and the previous action; no common-sense or semantic-grounding head. The "Baseline" row
# of scripts/reproduce_roomnav.py.
#   langnav train roomnav --preset baseline --out RUN
model:
  cp_next: false
  cp_rs: false
  re: false
  sg_crd: false
  sg_pn: false
train:
  stages:
    - {name: teacher, iterations: 600, feedback: teacher}
    - {name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5}
