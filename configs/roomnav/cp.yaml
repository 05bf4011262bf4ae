# Base navigator + common-sense planning: the next-room head (CP_Nxt, fed to stage 2) and the
# room-sequence decoder (CP_RS) whose states the actions attend over. The "+ CP" row.
#   langnav train roomnav --preset cp --out RUN
model:
  cp_next: true
  cp_rs: true
  re: false
  sg_crd: false
  sg_pn: false
train:  # the default stages with the CP terms' weights only
  stages:
    - {name: teacher, iterations: 600, feedback: teacher, loss_weights: {next_room: 0.5, room_sequence: 0.5}}
    - {name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5, loss_weights: {next_room: 0.5, room_sequence: 0.5}}
