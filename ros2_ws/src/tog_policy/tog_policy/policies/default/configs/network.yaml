rnn_type: gru
rnn_hidden: 128
rnn_layers: 1
input_mlp:
- 256
mlp:
- 128
activation: elu
init_log_std: -0.7
init_log_std_by_action: {}
min_log_std: -5.0
max_log_std: 1.0
critic: separate
critic_inputs: privileged
