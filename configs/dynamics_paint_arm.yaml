# The world model that paints the arm (DynamicsConfig.paint_arm): the conv world model of 6233cbc of
# configs/dynamics_conv_policy.yaml, fine-tuned with the arm rendered at every predicted proprio
# state from the arm's kinematic model and the camera (sitcom_gym.envs.arm_painter) and pasted over
# its frame, inside the 10-step unrolls. The network is left to predict the rest of the scene: the
# floor the arm uncovers and the objects it moves. Same losses as the policy-consistency fine-tune
# (pixel, state, and the frozen SFT VLA's action KL and object L1 on imagined vs true frames).
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt  # its start
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_paint_arm.yaml
# Data: the three folders of configs/dynamics_conv.yaml (their collection commands are in its header).
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_paint_arm
init_checkpoint: outputs/dynamics_finetuned_6233cbc.pt
holdout_every: 10
seed: 0
num_threads: 2
curriculum: ["10:5:3000"]
max_minutes: 60
lr: 3.0e-4
warmup_steps: 100
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: none
perceptual_weight: 0.0
state_weight: 2.0
policy_loss_policy: outputs/vla_sft_8c730a2.pt
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
model:
  arch: conv_film
  image_size: 64
  paint_arm: sim
