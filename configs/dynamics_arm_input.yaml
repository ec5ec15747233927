# The world model of 6233cbc (shipped 2026-12-17 to 2026-12-23) given the arm as an input (ConvFiLMConfig.arm_input): at every step the
# arm is rendered at the predicted proprio state from its kinematic model and the camera
# (sitcom_gym.envs.arm_painter) and fed to the decoder, RGB and mask, through a zero-initialised
# layer; a learned per-pixel gate inside the arm's silhouette blends the painted arm into the
# network's frame (half open at the start): a soft paste the network can shut pixel by pixel. The
# aim: the network still draws the scene, so it can move a carried object with the fingers and shut
# the gate where an object stands in front of them. Data: the three folders of configs/dynamics_conv.yaml;
# losses: pixel, state, LPIPS (weight 16, about a quarter of the loss at the start), and the frozen
# SFT@8c730a2's action KL and object L1 on imagined vs true frames.
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt  # its start
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   (the three collections of configs/dynamics_conv.yaml with --policy outputs/vla_sft_8c730a2.pt)
#   python -m trainers.dynamics --config configs/dynamics_arm_input.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_arm_input
init_checkpoint: outputs/dynamics_finetuned_6233cbc.pt
holdout_every: 10
seed: 0
num_threads: 2
curriculum: ["10:5:3000"]
max_minutes: 55
lr: 3.0e-4
warmup_steps: 100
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
