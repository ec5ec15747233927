# The world model of 6233cbc (shipped 2026-12-17 to 2026-12-23) fine-tuned on the distribution of the policy that plans with it: the
# imagination-tolerant SFT VLA (vla_imagination, shipped as vla_sft.pt since b1c80a9) proposes the
# candidates and follows them up, but the world model of 6233cbc never saw its rollouts. Its five
# folders: the three of configs/dynamics_conv.yaml (SFT@8c730a2) plus that VLA's own episodes at
# temperature 1 and greedy, with the policy-consistency loss of configs/dynamics_conv_policy.yaml
# now read with that VLA.
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt  # its start
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   (the three collections of configs/dynamics_conv.yaml with --policy outputs/vla_sft_8c730a2.pt)
#   python -m sitcom_gym.trainers.collect --out outputs/data/wm_imagination_t1 --domain sim \
#       --policy sitcom_gym/checkpoints/vla_sft.pt --temperature 1.0 --episodes-per-task 40 \
#       --max-attempts-per-task 40 --keep-failures true --seed 8100
#   python -m sitcom_gym.trainers.collect --out outputs/data/wm_imagination_greedy --domain sim \
#       --policy sitcom_gym/checkpoints/vla_sft.pt --episodes-per-task 25 --max-attempts-per-task 25 \
#       --keep-failures true --seed 9100
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_imagination.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
            outputs/data/wm_imagination_t1, outputs/data/wm_imagination_greedy]
out_dir: outputs/runs/dynamics_imagination
init_checkpoint: outputs/dynamics_finetuned_6233cbc.pt
holdout_every: 10
seed: 0
num_threads: 1
curriculum: ["10:5:3000"]
max_minutes: 55
lr: 1.0e-4
warmup_steps: 50
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: none
perceptual_weight: 0.0
state_weight: 2.0
policy_loss_policy: sitcom_gym/checkpoints/vla_sft.pt
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
