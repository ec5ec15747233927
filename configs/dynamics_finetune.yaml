# World-model fine-tuning on in-domain sim episodes (expert demos + noisy rollouts incl. failures),
# plain one-step training (no DAgger). Starts from the pretrained base model (configs/dynamics_pretrain.yaml).
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_finetune.yaml
# Its data (the expert as it was before commit 2997612, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_mixed --domain sim --noise 0.15 \
#       --episodes-per-task 60 --max-attempts-per-task 60 --keep-failures true --seed 2000 --expert-max-step 0.05
#   python -m sitcom_gym.trainers.collect --out outputs/data/sim_expert --domain sim --episodes-per-task 25 \
#       --seed 0 --expert-max-step 0.05
data_dirs: [outputs/data/sim_mixed, outputs/data/sim_expert]
out_dir: outputs/runs/dynamics_finetune
init_checkpoint: outputs/runs/dynamics_pretrain/model.pt
holdout_every: 10
seed: 1
num_threads: 1
steps: 2500
max_minutes: 12
batch_size: 32
lr: 1.0e-3
warmup_steps: 50
l_train: 1
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 1000.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 1.0
perceptual_batch: 4
perceptual_every: 8
state_weight: 2.0
