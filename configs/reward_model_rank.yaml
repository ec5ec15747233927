# Stage 2 of the shipped reward model: fine-tune the frame-regression model (configs/reward_model.yaml)
# with a pairwise ranking loss on planning candidate sets recorded on training seeds:
#   python -m sitcom_gym.trainers.reward_candidates --episodes-per-task 8
#   python -m sitcom_gym.trainers.reward_model --config configs/reward_model_rank.yaml
# Its data (the expert as it was before commit 2997612, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_mixed --domain sim --noise 0.15 \
#       --episodes-per-task 60 --max-attempts-per-task 60 --keep-failures true --seed 2000 --expert-max-step 0.05
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_expert --domain sim --episodes-per-task 25 \
#       --seed 0 --expert-max-step 0.05
data_dirs: [outputs/data/sim_mixed, outputs/data/sim_expert]
candidate_data: outputs/data/reward_candidates.npz
init_from: outputs/runs/reward_model/reward_model.pt
out_dir: outputs/runs/reward_model_rank
export_path: sitcom_gym/checkpoints/reward_model.pt
steps: 600
batch_size: 32
rank_sets: 16
rank_weight: 1.0
rank_scale: 0.05
lr: 0.0003
blur_prob: 0.5
huber_beta: 0.05
model:
  channels: 24
  hidden: 256
eval_every: 200
checkpoint_every: 100
seed: 0
num_threads: 1
