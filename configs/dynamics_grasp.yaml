# The world model of 6233cbc (shipped 2026-12-17 to 2026-12-23) fine-tuned to resolve grasps as the simulator does: the recipe of its
# last run (configs/dynamics_conv_policy.yaml's second run: the same three folders, losses and
# frozen SFT@8c730a2 in the policy-consistency loss) with the finger opening's error weighted by
# 1 + 20 |true opening change| (losses.DynamicsLoss.opening_weight). The steps where the gripper
# closes, or a held object slips out, then carry a share of the state loss.
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt  # its start
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   (the three collections of configs/dynamics_conv.yaml with --policy outputs/vla_sft_8c730a2.pt)
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_grasp.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_grasp
init_checkpoint: outputs/dynamics_finetuned_6233cbc.pt
holdout_every: 10
seed: 0
num_threads: 2
curriculum: ["10:5:2500"]
max_minutes: 50
lr: 1.0e-4
warmup_steps: 50
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: none
perceptual_weight: 0.0
state_weight: 2.0
opening_weight: 20.0
policy_loss_policy: outputs/vla_sft_8c730a2.pt
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
