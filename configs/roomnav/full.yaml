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
