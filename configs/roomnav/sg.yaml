# Base navigator + semantic grounding: the room recognizer (RE, fed to stage 2), current-room
# detection (SG_CRD) and the passed-room question (SG_PN) on the stage-1 state. The "+ SG" row, and
# with `langnav eval roomnav --sil-steps 20` the "+ SG + SIL" row.
#   langnav train roomnav --preset sg --out RUN
model:
  cp_next: false
  cp_rs: false
  re: true
  sg_crd: true
  sg_pn: true
train:  # the default stages with the SG terms' weights only
  stages:
    - {name: teacher, iterations: 600, feedback: teacher, loss_weights: {recognizer: 1.0, current_room: 0.5, passed_room: 0.5}}
    - {name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5, loss_weights: {recognizer: 1.0, current_room: 0.5, passed_room: 0.5}}
