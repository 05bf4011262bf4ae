# The reference's recurrent width (512; it stacks two LSTM layers, langnav's actor-critic has one):
# about four times slower per update than the default's 128 on a CPU core.
#   langnav train objectnav --preset reference --out RUN
model:
  hidden: 512
  recurrent: lstm
