# The SFT VLA fine-tuned to act on the world model's imagined frames as it acts on rendered ones
# (issue 13's "policy that tolerates imagination"; the World Model's proposal policy): it distils itself, the frozen SFT VLA reading the
# rendered frame being the target for the copy reading the imagined twin (and the rendered frame).
# Windows of 10 steps (the planning horizon) of the world-model collections are imagined by the world
# model of 6233cbc (shipped 2026-12-17 to 2026-12-23) along their recorded actions. Data: the three folders of configs/dynamics_conv.yaml (their
# collection commands are in its header).
# Teacher and starting weights: SFT@8c730a2, the SFT before this fine-tune (the fine-tune itself ships as
# vla_sft_imagination.pt, the name "sft-imagination"; it was vla_sft.pt from b1c80a9 to 1.0.0).
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt
#   python -m sitcom_gym.trainers.vla_imagination --config configs/vla_imagination.yaml
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
policy: outputs/vla_sft_8c730a2.pt
world_model: outputs/dynamics_finetuned_6233cbc.pt
horizon: 10
window_stride: 4
holdout_every: 10
out_dir: outputs/runs/vla_imagination
export_path: ""
steps: 3000
batch_size: 32
lr: 3.0e-4
warmup_steps: 100
imagined_weight: 1.0
rendered_weight: 1.0
object_weight: 1.0
eval_every: 500
seed: 0
num_threads: 2
