# The full Semantically Grounded Navigator (the default of `langnav train roomnav`): CP_Nxt + CP_RS +
# RE + SG_CRD + SG_PN, two stages per step. The "+ CP + SG" row, and with
# `langnav eval roomnav --sil-steps 20` the "+ CP + SG + SIL" row.
#   langnav train roomnav --preset full --out RUN
model:
  cp_next: true
  cp_rs: true
  re: true
  sg_crd: true
  sg_pn: true
train:  # the default stages (λ of every head: langnav/tasks/roomnav/config.py HEAD_WEIGHTS)
  stages:
    - {name: teacher, iterations: 600, feedback: teacher, loss_weights: {next_room: 0.5, room_sequence: 0.5, recognizer: 1.0, current_room: 0.5, passed_room: 0.5}}
    - {name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5, loss_weights: {next_room: 0.5, room_sequence: 0.5, recognizer: 1.0, current_room: 0.5, passed_room: 0.5}}
