# Learned reward model shipped as sitcom_gym/checkpoints/reward_model.pt
# python -m sitcom_gym.trainers.reward_model --config configs/reward_model.yaml
# Its data (the expert as it was before commit 2997612, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_mixed --domain sim --noise 0.15 \
#       --episodes-per-task 60 --max-attempts-per-task 60 --keep-failures true --seed 2000 --expert-max-step 0.05
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_expert --domain sim --episodes-per-task 25 \
#       --seed 0 --expert-max-step 0.05
data_dirs: [outputs/data/sim_mixed, outputs/data/sim_expert]
out_dir: outputs/runs/reward_model
export_path: sitcom_gym/checkpoints/reward_model.pt
steps: 1500
batch_size: 64
lr: 0.001
blur_prob: 0.5
eval_every: 500
checkpoint_every: 250
seed: 0
num_threads: 2
model:
  channels: 24
  hidden: 256
huber_beta: 0.05
