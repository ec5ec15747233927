# SFT compact VLA: the base fine-tuned on 100 "sim"-domain expert trajectories (25 per task,
# outputs/data/sim_expert), as the paper fine-tunes OpenVLA on 100 SIMPLER trajectories.
# Needs sitcom_gym/checkpoints/vla_base.pt (configs/vla_base.yaml).
# No-op transitions (the expert idling once the task is done: ~75% of its frames) are dropped,
# as OpenVLA drops no-op actions from its fine-tuning data; kept, they teach the VLA to stand still.
# python -m sitcom_gym.trainers.vla_sft --config configs/vla_sft.yaml
data: [outputs/data/sim_expert]
episodes_per_task: 25
drop_noops: true
init_from: sitcom_gym/checkpoints/vla_base.pt
refit_action_stats: true
run_dir: outputs/runs/vla_sft
export_path: sitcom_gym/checkpoints/vla_sft.pt
steps: 1500
batch_size: 32
lr: 0.0003
label_sigma_bins: 2.0
warmup_steps: 50
shift_augment: 4
eval_every: 500
eval_episodes_per_task: 2
eval_domain: sim
checkpoint_every: 250
seed: 0
threads: 1
