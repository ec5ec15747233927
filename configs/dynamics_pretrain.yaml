# World-model pretraining on bridge-domain episodes (stand-in for BridgeV2), from scratch.
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_pretrain.yaml
# Its data (the session-1 expert, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/bridge_expert --domain bridge --noise 0.05 \
#       --episodes-per-task 100 --max-attempts-per-task 300 --seed 5000 --expert-max-step 0.05
data_dirs: [outputs/data/bridge_expert]
out_dir: outputs/runs/dynamics_pretrain
holdout_every: 10
seed: 0
num_threads: 1
steps: 4000
max_minutes: 25
batch_size: 32
lr: 7.0e-4
warmup_steps: 100
l_train: 1
l1_weight: 10.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 1.0
perceptual_batch: 4
perceptual_every: 8
state_weight: 0.5
image_size: 64
patch_size: 8
dim: 96
heads: 4
encoder_layers: 2
decoder_layers: 2
mlp_ratio: 2
