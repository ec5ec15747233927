# The learned reward shipped as sitcom_gym/checkpoints/reward_ranker.pt (reward="learned"):
#   python -m sitcom_gym.trainers.reward_ranker --config configs/reward_ranker.yaml
# Its data: SITCOM-EnvSim decisions on training seeds, every decision's candidates rendered (EnvSim)
# and imagined by the world model of 6233cbc (oracle replay), a random candidate executed at a quarter
# of the decisions. Two proposal policies, so the ranker sees the candidates of both:
# SFT@8c730a2 on seeds 60000-60059 and the imagination-tolerant SFT of b1c80a9 on seeds 61000-61059
# (the world model of 6233cbc in both; the pipeline's reward_candidates stages read their own models):
#   git show 8c730a2:sitcom_gym/checkpoints/vla_sft.pt > outputs/vla_sft_8c730a2.pt  # SFT@8c730a2
#   git show 6233cbc:sitcom_gym/checkpoints/dynamics_finetuned.pt > outputs/dynamics_finetuned_6233cbc.pt
#   python -m sitcom_gym.trainers.reward_candidates --out outputs/data/rank_train.npz \
#       --episodes-per-task 60 --first-seed 60000 --explore 0.25 --policy outputs/vla_sft_8c730a2.pt \
#       --world-model outputs/dynamics_finetuned_6233cbc.pt
#   python -m sitcom_gym.trainers.reward_candidates --out outputs/data/rank_train_imagination.npz \
#       --episodes-per-task 60 --first-seed 61000 --explore 0.25 --policy sitcom_gym/checkpoints/vla_sft_imagination.pt \
#       --world-model outputs/dynamics_finetuned_6233cbc.pt --num-threads 2
# The object locator is the imagination-tolerant SFT VLA's object head (shipped as vla_sft_imagination.pt).
data_files: [outputs/data/rank_train.npz, outputs/data/rank_train_imagination.npz]
out_dir: outputs/runs/reward_ranker
export_path: sitcom_gym/checkpoints/reward_ranker.pt
locator: sft-imagination
frames: [rendered, imagined]
max_seed: 89999
val_every_nth_seed: 5
steps: 4000
sets_per_batch: 64
lr: 0.003
weight_decay: 0.05
dropout: 0.3
hidden: 64
layers: 2
set_context: true
list_temperature: 0.05
pair_weight: 1.0
regression_weight: 0.1
grasp_weight: 2.0
eval_every: 500
checkpoint_every: 250
seed: 0
num_threads: 2  # the shipped ranker (046d1fa) was trained on 2 threads (17 s)
