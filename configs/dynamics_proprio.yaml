# The history world model (configs/dynamics_history.yaml) given a proprio MLP (ConvFiLMConfig.proprio_hidden):
# the end effector's next pose comes from the state, the action, the previous step and the controller
# target's offset (carried along the plan: the target moves by each action, clipped as the task env
# clips it), not from the frame's features; the finger opening still comes from the state head, which
# sees what lies between the fingers. The MLP is fitted alone on 10-step state unrolls of the training
# episodes (proprio_steps, no frames: about 6 min on 2 threads); every other weight is the history
# model's (steps: 0, no joint training after the fit).
#   python -m trainers.dynamics --config configs/dynamics_proprio.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_proprio
init_checkpoint: outputs/runs/dynamics_history/model.pt
holdout_every: 10
seed: 0
num_threads: 2
proprio_steps: 12000
proprio_batch: 256
proprio_lr: 1.0e-3
l_train: 10
steps: 0
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 16.0
perceptual_batch: 8
perceptual_every: 2
state_weight: 2.0
policy_loss_policy: outputs/vla_sft_8c730a2.pt
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
arch: conv_film
conv_film:
  image_size: 64
  arm_input: sim
  background: true
  history: true
  proprio_hidden: 512
