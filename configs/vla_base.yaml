# Base compact VLA: "bridge"-domain expert demonstrations only (our stand-in for BridgeV2).
# Collect the demonstrations first (scripted expert, 5% action noise, 100 successes per task):
#   python -m sitcom_gym.trainers.collect --out outputs/data/bridge_demos --domain bridge --noise 0.05 \
#       --episodes-per-task 100 --seed 5000
# python -m sitcom_gym.trainers.vla_sft --config configs/vla_base.yaml
data_dirs: [outputs/data/bridge_demos]
trim_idle_tail: true
drop_noops: true
noop_translation: 0.006
noop_rotation: 0.06
gripper_lookahead: 2
out_dir: outputs/runs/vla_base
export_path: sitcom_gym/checkpoints/vla_base.pt
steps: 4000
batch_size: 32
lr: 0.001
warmup_steps: 200
label_sigma_bins: 2.0
shift_augment: 4
model:
  patch_size: 16
  stem: conv
  max_words: 12
  d_model: 128
  depth: 4
  heads: 4
  use_state: true
  keypoints: 32
  dropout: 0.0
# The object head: source/target positions (from a simulator replay of each episode) as an
# auxiliary target. Without it the image encoder never learns where the objects are and the
# policy replays the mean motion (0% success in the runs of 2026-12-12 before commit 2997612 added it).
object_loss_weight: 5.0
eval_every: 4000
eval_episodes_per_task: 3
eval_domain: sim
checkpoint_every: 250
seed: 0
num_threads: 2
