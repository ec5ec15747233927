# Base compact VLA: "bridge"-domain expert demonstrations only (our stand-in for BridgeV2).
# python -m sitcom_gym.trainers.vla_sft --config configs/vla_base.yaml
data: [outputs/data/bridge_expert]
trim_idle_tail: true
run_dir: outputs/runs/vla_base
export_path: sitcom_gym/checkpoints/vla_base.pt
steps: 2000
batch_size: 32
lr: 0.0003
warmup_steps: 100
shift_augment: 4
patch_size: 16
stem: conv
max_words: 12
d_model: 128
depth: 4
heads: 4
use_state: true
keypoints: 32
dropout: 0.0
eval_every: 1000
eval_episodes_per_task: 2
eval_domain: sim
checkpoint_every: 250
seed: 0
threads: 1
