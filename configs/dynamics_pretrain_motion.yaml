# World-model pretraining, stage 2 (bridge domain): continues stage 1 (configs/dynamics_pretrain.yaml)
# with the motion-weighted pixel L1. Stage 1's plain L1 made the image branch collapse to copying the
# input frame (only ~1.5% of the pixels change per step); see sitcom_gym/world_model/losses.py.
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_pretrain_motion.yaml
# Its data (the session-1 expert, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/bridge_expert --domain bridge --noise 0.05 \
#       --episodes-per-task 100 --max-attempts-per-task 300 --seed 5000 --expert-max-step 0.05
data_dirs: [outputs/data/bridge_expert]
out_dir: outputs/runs/dynamics_pretrain_motion
init_checkpoint: outputs/runs/dynamics_pretrain/model.pt
holdout_every: 10
seed: 3
num_threads: 1
steps: 3000
max_minutes: 15
batch_size: 32
lr: 1.0e-3
warmup_steps: 50
l_train: 1
l1_weight: 10.0
motion_weight: 50.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 1.0
perceptual_batch: 4
perceptual_every: 8
state_weight: 0.5
