# The world model of 6233cbc (shipped 2026-12-17 to 2026-12-23) fine-tuned with the perceptual term the paper trains with (L1 + LPIPS;
# here the shift-tolerant LPIPS of stlpips-pytorch, which loads offline). Every model without arm
# painting draws the moving arm as a fingerless blob and leaves grey smudges where the arm uncovers
# the floor; the pixel losses average those out, a perceptual distance does not. Data, pixel, state
# and policy-consistency losses as in the shipped model's last run (configs/dynamics_conv_policy.yaml's
# second run, with the frozen SFT@8c730a2), from its weights, at the learning rate and budget of
# configs/dynamics_grasp.yaml. The perceptual weight makes LPIPS about a quarter of the loss at the
# start (at 4 it was under a tenth).
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt  # its start
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   (the three collections of configs/dynamics_conv.yaml with --policy outputs/vla_sft_8c730a2.pt)
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_lpips.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_lpips
init_checkpoint: outputs/dynamics_finetuned_6233cbc.pt
holdout_every: 10
seed: 0
num_threads: 2
curriculum: ["10:5:2000"]
max_minutes: 45
lr: 1.0e-4
warmup_steps: 50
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
