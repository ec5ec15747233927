# The shipped world model (dynamics_finetuned.pt since 2026-12-16): the conv world model of
# configs/dynamics_conv.yaml fine-tuned so that the SFT VLA reads its imagined frames as it reads
# the rendered ones (issue 13's "policy-aware loss"): the usual pixel and state losses plus the KL
# between the frozen VLA's action-token distributions on imagined vs true frames and the L1 between
# its object-head estimates (sitcom_gym.world_model.losses.PolicyConsistencyLoss), over 10-step
# unrolls on the model's own predictions (the planning horizon).
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_conv_policy.yaml
# Data: the three folders of configs/dynamics_conv.yaml (their collection commands are in its header;
# the shipped model's were collected by the pipeline, `make checkpoints PIPELINE_ARGS="--until wm_sft_greedy"`,
# with the rebuilt SFT VLA). In the pipeline (stage dynamics_conv_policy) init_checkpoint and
# policy_loss_policy point at the dynamics_conv and vla_sft stages' outputs.
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_conv_policy
init_checkpoint: sitcom_gym/checkpoints/dynamics_finetuned.pt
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
policy_loss_policy: sft
policy_action_weight: 1.0
policy_object_weight: 1.0
policy_loss_frames: 16
checkpoint_every: 250
