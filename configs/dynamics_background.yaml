# The painted-arm world model (configs/dynamics_arm_input.yaml, then 2500 steps more at lr 1.5e-4 into
# outputs/runs/dynamics_arm_input_long; see docs/RESULTS.md) given a background frame
# (DynamicsConfig.background): the per-pixel median of the training frames, i.e. the table, the
# robot's base and the targets that stand in one place. The encoder reads it beside the input frame,
# and a learned per-pixel gate (nearly shut at the start) composites it, so the floor the arm
# uncovers is recalled instead of drawn. Data and losses as in configs/dynamics_arm_input.yaml.
#   python -m trainers.dynamics --config configs/dynamics_background.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_background
init_checkpoint: outputs/runs/dynamics_arm_input_long/model.pt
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
model:
  arch: conv_film
  image_size: 64
  arm_input: sim
  background: true
