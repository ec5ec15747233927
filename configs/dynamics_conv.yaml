# The first run of the shipped world model's line (dynamics_finetuned.pt since 6c18716; the shipped
# model is fine-tuned from it, configs/pipeline.yaml): a conv U-Net with FiLM conditioning (arch conv_film), trained from scratch
# on in-domain sim episodes on the planner's distribution, with a multi-step curriculum (DAgger-style
# unrolls on its own predictions: 1, then 3, 6 and 10 steps, the planning horizon).
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_conv.yaml
# Its data (seeds below the validation range; task k uses seed + k * 10000 + i):
#   python -m sitcom_gym.trainers.collect --out outputs/data/wm_expert_noisy --domain sim --noise 0.15 \
#       --episodes-per-task 50 --max-attempts-per-task 50 --keep-failures true --seed 7000
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # the SFT of those days
#   python -m sitcom_gym.trainers.collect --out outputs/data/wm_sft_t1 --domain sim --policy outputs/vla_sft_8c730a2.pt \
#       --temperature 1.0 --episodes-per-task 40 --max-attempts-per-task 40 --keep-failures true --seed 8000
#   python -m sitcom_gym.trainers.collect --out outputs/data/wm_sft_greedy --domain sim --policy outputs/vla_sft_8c730a2.pt \
#       --episodes-per-task 25 --max-attempts-per-task 25 --keep-failures true --seed 9000
# One thread: on the 2 cores a second torch thread competing with any other process is ~8x slower.
data_dirs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
out_dir: outputs/runs/dynamics_conv
holdout_every: 10
seed: 0
num_threads: 1
curriculum: ["1:32:3000", "3:12:2000", "6:8:1500", "10:5:1000"]
max_minutes: 150
lr: 1.0e-3
warmup_steps: 200
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 0.0
perceptual: none
perceptual_weight: 0.0
state_weight: 2.0
checkpoint_every: 250
arch: conv_film
conv_film:
  image_size: 64
  patch_size: 4
  channels: 48
  encoder_blocks: 1
  middle_blocks: 3
  decoder_blocks: 2
  cond_dim: 128
