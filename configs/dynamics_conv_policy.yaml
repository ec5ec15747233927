# The world model of 6233cbc (dynamics_finetuned.pt from 2026-12-17 to 2026-12-23; the shipped one is
# fine-tuned from it): the conv world model of configs/dynamics_conv.yaml
# fine-tuned so that the SFT VLA reads its imagined frames as it reads the rendered ones (issue 13's
# "policy-aware loss"): the usual pixel and state losses plus the KL between the frozen VLA's
# action-token distributions on imagined vs true frames and the L1 between its object-head
# estimates (sitcom_gym.world_model.losses.PolicyConsistencyLoss), over 10-step unrolls on the
# model's own predictions (the planning horizon). Two runs of this config, the second resuming the
# first's weights with a lower learning rate:
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_conv_policy.yaml
#   python -m sitcom_gym.trainers.dynamics --config configs/dynamics_conv_policy.yaml \
#       --init-checkpoint outputs/runs/dynamics_conv_policy/model.pt --out-dir outputs/runs/dynamics_conv_policy_long \
#       --lr 1.5e-4 --warmup-steps 50 --curriculum 10:5:3500 --max-minutes 62
# (the pipeline's stages dynamics_conv_policy and dynamics_conv_policy_long). Data: the three folders
# of configs/dynamics_conv.yaml (their collection commands are in its header). In the pipeline,
# init_checkpoint and policy_loss_policy point at the earlier stages' outputs; the shipped model's
# first run read the pipeline's collections and its rebuilt SFT VLA, its second run the
# collections of the shipped SFT VLA and that VLA (docs/RESULTS.md).
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_conv_policy
init_checkpoint: outputs/runs/dynamics_conv/model.pt
holdout_every: 10
seed: 0
num_threads: 1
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
policy_loss_policy: outputs/vla_sft_8c730a2.pt  # SFT@8c730a2 (git show, configs/dynamics_conv.yaml)
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
