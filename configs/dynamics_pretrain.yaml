# World-model pretraining on bridge-domain episodes (stand-in for BridgeV2), from scratch.
# python -m sitcom_gym.trainers.dynamics --config configs/dynamics_pretrain.yaml
# Its data (the expert as it was before commit 2997612, up to 5 cm per step, hence --expert-max-step 0.05):
#   python -m sitcom_gym.trainers.collect --out outputs/data/bridge_expert --domain bridge --noise 0.05 \
#       --episodes-per-task 100 --max-attempts-per-task 300 --seed 5000 --expert-max-step 0.05
# Loss: only ~1.5% of the pixels change per step, so plain L1 is minimised by copying the input
# frame. The pixel terms are motion-weighted (1 + 50 |true change|), with a squared term whose
# gradient grows with the miss (mse_weight); the model's compositing mask keeps static pixels unchanged.
data_dirs: [outputs/data/bridge_expert]
out_dir: outputs/runs/dynamics_pretrain
holdout_every: 10
seed: 0
num_threads: 1
steps: 4000
max_minutes: 20
batch_size: 32
lr: 1.0e-3
warmup_steps: 100
l_train: 1
l1_weight: 10.0
motion_weight: 50.0
mse_weight: 1000.0
perceptual: stlpips_alex_shift_tolerant
perceptual_weight: 1.0
perceptual_batch: 4
perceptual_every: 8
state_weight: 2.0
arch: patch_transformer
patch_transformer:
  image_size: 64
  patch_size: 8
  dim: 96
  heads: 4
  encoder_layers: 2
  decoder_layers: 2
  mlp_ratio: 2
