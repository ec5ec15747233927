# SFT compact VLA: the base fine-tuned on 100 "sim"-domain expert trajectories (25 per task),
# as the paper fine-tunes OpenVLA on 100 SIMPLER trajectories. Needs sitcom_gym/checkpoints/vla_base.pt.
# python -m sitcom_gym.trainers.vla_sft --config configs/vla_sft.yaml
data: [outputs/data/sim_expert]
episodes_per_task: 25
init_from: sitcom_gym/checkpoints/vla_base.pt
refit_action_stats: true
run_dir: outputs/runs/vla_sft
export_path: sitcom_gym/checkpoints/vla_sft.pt
steps: 1500
batch_size: 32
lr: 0.0002
warmup_steps: 50
shift_augment: 4
eval_every: 500
eval_episodes_per_task: 2
eval_domain: sim
checkpoint_every: 250
seed: 0
threads: 1
