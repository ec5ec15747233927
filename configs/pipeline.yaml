# Every shipped checkpoint from nothing: data collection, base VLA, SFT with its rollout round, the
# world models and the learned rewards (candidate ranker, frame reward model), in one resumable command (see trainers/pipeline.py):
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --dry-run   # plan and time
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml             # run / resume
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --install   # + copy into sitcom_gym/checkpoints
# or `make checkpoints` (run) and `make install-checkpoints` (run, then install).
# Stages marked `optional: GROUP` run only with `--with GROUP` (or when `--only` names them); every
# other run, `make checkpoints` included, lists them as optional and leaves them out. The one group,
# gpu_world_model (at the end), is a wider world model for one GPU and its planner-distribution data:
#   python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --with gpu_world_model
#
# A stage runs `python -m <module> --config <config updated with args>` in the work folder (default:
# the current one). `config` paths are relative to this file's folder; every other path to the work
# folder. Stages run in this order; each lists the files and folders it reads (`inputs`) and makes
# (`outputs`); `workdirs` are run folders it owns (their checkpoints make a killed stage resume).
# Records, effective configs and logs: outputs/pipeline/<stage>/.
#
# The recipes are those of the shipped checkpoints (their configs, seeds, episode counts); the
# trainer configs' own `export_path` (straight into sitcom_gym/checkpoints) is blanked: installing
# happens only with --install. Where a recipe once read a shipped checkpoint (`--policy sft`,
# `init_from: sitcom_gym/checkpoints/vla_base.pt`), the stage reads the output of the stage that
# makes it instead; `shipped_refs` makes any such reference an error.
#
# expected_minutes: where "measured", the stage's time in a pipeline run on the 2-core machine
# (2026-12-16, docs/RESULTS.md); otherwise the recorded durations of the individual runs that made
# the shipped checkpoints (their train_seconds, RESULTS.md, file times of the data folders);
# "estimate" marks stages with no recorded duration. See docs/history/issue-16-pipeline.md.
# Summed, ~13.3 hours on the 2-core machine (the VLA stages 1-10 ~3.8 h, the DAgger stages 11-13 ~0.9 h, dynamics_conv ~2 h,
# dynamics_conv_policy and dynamics_conv_policy_long ~1.6 h, the three painted-arm stages ~1.7 h, the two
# proprio stages ~0.25 h, the two reward_candidates stages ~1.8 h);
# `--dry-run` prints the sum.
state_dir: outputs/pipeline
runner: subprocess
heartbeat_s: 120
# Names left out of folder digests: temporary files and the object-position replay cache that the
# VLA trainer writes into the episode folders it reads (sitcom_gym/data/replay.py).
digest_ignore: [".*", "__pycache__", "object_positions.npz"]
# Values that would read the shipped checkpoints: a from-nothing pipeline must not (an error).
shipped_refs: [sitcom_gym/checkpoints, sft, base, finetuned]
# Config fields whose values are never checkpoints: the names above are not references there
# (the ranker's feature_set 'base' is a feature list).
not_checkpoint_fields: [feature_set]

stages:
  # ---------------------------------------------------------------- data for the VLA
  - name: bridge_demos
    description: base-VLA demonstrations, bridge domain (stand-in for BridgeV2), successes only
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/bridge_demos, domain: bridge, noise: 0.05, episodes_per_task: 100, seed: 5000,
           expert_max_step: 0.02}
    outputs: [outputs/data/bridge_demos]
    expected_minutes: 13.2  # measured 2026-12-16 in a pipeline run: 790 s (1.6-2.0 s an episode)

  - name: sim_demos
    description: the 100 SFT demonstrations, sim domain
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_demos, domain: sim, noise: 0.05, episodes_per_task: 25, seed: 20000,
           expert_max_step: 0.02}
    outputs: [outputs/data/sim_demos]
    expected_minutes: 3.4  # measured 2026-12-16 in a pipeline run: 204 s

  - name: sim_scenes
    description: noisy-expert sim episodes (failures kept), frames for the VLA's object head
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_scenes, domain: sim, noise: 0.15, keep_failures: true, episodes_per_task: 100,
           max_attempts_per_task: 100, seed: 1000, expert_max_step: 0.02}
    outputs: [outputs/data/sim_scenes]
    expected_minutes: 12.6  # measured 2026-12-16 in a pipeline run: 756 s

  - name: sim_mixed
    description: noisy 5 cm-step expert sim episodes (failures kept); VLA object head and reward model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_mixed, domain: sim, noise: 0.15, episodes_per_task: 60, max_attempts_per_task: 60,
           keep_failures: true, seed: 2000, expert_max_step: 0.05}
    outputs: [outputs/data/sim_mixed]
    expected_minutes: 5.5  # measured 2026-12-16 in a pipeline run: 328 s

  - name: sim_expert
    description: 5 cm-step expert sim episodes; VLA object head and reward model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_expert, domain: sim, episodes_per_task: 25, seed: 0, expert_max_step: 0.05}
    outputs: [outputs/data/sim_expert]
    expected_minutes: 2.3  # measured 2026-12-16 in a pipeline run: 135 s

  # ---------------------------------------------------------------- VLA: base, SFT round 0, its rollouts, SFT
  - name: vla_base
    description: base compact VLA, bridge-domain demonstrations only
    module: sitcom_gym.trainers.vla_sft
    config: vla_base.yaml
    config_class: sitcom_gym.trainers.vla_sft:VLASFTConfig
    args: {export_path: ""}
    inputs: [outputs/data/bridge_demos]
    outputs: [outputs/runs/vla_base/policy.pt]
    workdirs: [outputs/runs/vla_base]
    expected_minutes: 18  # measured 2026-12-16: 832 s with the replays cached + ~4 min of replays (2 workers)

  - name: vla_sft_round0
    description: the SFT recipe without the policy's own rollouts (the SFT shipped in 122a6a3, run vla_sft_noshift6k); its rollouts feed vla_sft
    module: sitcom_gym.trainers.vla_sft
    config: vla_sft.yaml
    config_class: sitcom_gym.trainers.vla_sft:VLASFTConfig
    args: {init_from: outputs/runs/vla_base/policy.pt, num_threads: 1, object_loss: smooth_l1, object_pretrain_steps: 0,
           object_data_dirs: [outputs/data/sim_scenes, outputs/data/sim_mixed, outputs/data/sim_expert],
           out_dir: outputs/runs/vla_sft_round0, export_path: ""}
    inputs: [outputs/runs/vla_base/policy.pt, outputs/data/sim_demos, outputs/data/sim_scenes, outputs/data/sim_mixed,
             outputs/data/sim_expert]
    outputs: [outputs/runs/vla_sft_round0/policy.pt]
    workdirs: [outputs/runs/vla_sft_round0]
    # 2026-12-16: 0.70 s a step on 1 thread with nothing beside it, x 6000 steps, + ~15 min of replays
    # (1 worker); the run that made it (stopped at step 509, resumed) took ~94 min beside one-core jobs
    expected_minutes: 85

  - name: sim_vla_rollouts
    description: greedy rollouts of vla_sft_round0 (failures kept), frames for the object head
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_vla_rollouts, domain: sim, policy: outputs/runs/vla_sft_round0/policy.pt,
           keep_failures: true, episodes_per_task: 50, max_attempts_per_task: 50, seed: 30000}
    inputs: [outputs/runs/vla_sft_round0/policy.pt]
    outputs: [outputs/data/sim_vla_rollouts]
    expected_minutes: 10  # measured 2026-12-16 in a pipeline run: 595 s, beside a one-core benchmark

  - name: sim_vla_rollouts_t1
    description: rollouts of vla_sft_round0 at temperature 1 (failures kept), frames for the object head
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_vla_rollouts_t1, domain: sim, policy: outputs/runs/vla_sft_round0/policy.pt,
           temperature: 1.0, keep_failures: true, episodes_per_task: 50, max_attempts_per_task: 50, seed: 31000}
    inputs: [outputs/runs/vla_sft_round0/policy.pt]
    outputs: [outputs/data/sim_vla_rollouts_t1]
    expected_minutes: 11  # measured 2026-12-16 in a pipeline run: 656 s, beside a one-core evaluation

  - name: vla_sft
    description: SFT compact VLA (base + 100 sim demos; object head also on other sim episodes and round-0 rollouts)
    module: sitcom_gym.trainers.vla_sft
    config: vla_sft.yaml
    config_class: sitcom_gym.trainers.vla_sft:VLASFTConfig
    args: {init_from: outputs/runs/vla_base/policy.pt, export_path: ""}
    inputs: [outputs/runs/vla_base/policy.pt, outputs/data/sim_demos, outputs/data/sim_scenes, outputs/data/sim_mixed,
             outputs/data/sim_expert, outputs/data/sim_vla_rollouts, outputs/data/sim_vla_rollouts_t1]
    outputs: [outputs/runs/vla_sft/policy.pt]
    workdirs: [outputs/runs/vla_sft]
    # 2026-12-16, a pipeline run: ~5 min of replays, the 12 000 object-head steps in 21.5 min, then
    # 6000 steps at ~2.5 steps a second (2 threads, nothing beside it)
    expected_minutes: 67

  # ---------------------------------------------------------------- VLA: DAgger on vla_sft's own states
  - name: sim_demos500
    description: 500 sim demonstrations (125 per task; the first 25 per task are sim_demos), for the DAgger VLA
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/sim_demos500, domain: sim, noise: 0.05, episodes_per_task: 125, max_attempts_per_task: 200,
           seed: 20000, expert_max_step: 0.02}
    outputs: [outputs/data/sim_demos500]
    expected_minutes: 3  # measured 2026-12-25: 175 s (505 attempts)

  - name: dagger_rollouts
    description: greedy rollouts of vla_sft on training seeds 40000+, every visited state labelled by the state-feedback expert (failures kept)
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/dagger_1, domain: sim, policy: outputs/runs/vla_sft/policy.pt, labeller: expert,
           keep_failures: true, episodes_per_task: 75, max_attempts_per_task: 75, seed: 40000}
    inputs: [outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/data/dagger_1]
    expected_minutes: 10  # measured 2026-12-25: ~10 min for the 300 episodes, beside an evaluation

  - name: vla_dagger
    description: vla_sft fine-tuned on the 500 demonstrations and its own relabelled rollouts (shipped as vla_sft.pt, the EnvSim proposal policy)
    module: sitcom_gym.trainers.vla_sft
    config: vla_dagger.yaml
    config_class: sitcom_gym.trainers.vla_sft:VLASFTConfig
    args: {init_from: outputs/runs/vla_sft/policy.pt, out_dir: outputs/runs/vla_dagger}
    inputs: [outputs/runs/vla_sft/policy.pt, outputs/data/sim_demos500, outputs/data/dagger_1]
    outputs: [outputs/runs/vla_dagger/policy.pt]
    workdirs: [outputs/runs/vla_dagger]
    expected_minutes: 40  # measured 2026-12-25: ~5 min of replays + 4000 steps in ~32 min, beside an evaluation

  # ---------------------------------------------------------------- world models
  - name: bridge_expert
    description: bridge-domain 5 cm-step expert episodes for the patch-transformer base world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/bridge_expert, domain: bridge, noise: 0.05, episodes_per_task: 100,
           max_attempts_per_task: 300, seed: 5000, expert_max_step: 0.05}
    outputs: [outputs/data/bridge_expert]
    expected_minutes: 11.7  # measured 2026-12-16 in a pipeline run: 700 s

  - name: dynamics_pretrain
    description: patch-transformer world model pretrained on bridge-domain episodes (shipped as dynamics_base.pt)
    module: sitcom_gym.trainers.dynamics
    config: dynamics_pretrain.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    inputs: [outputs/data/bridge_expert]
    outputs: [outputs/runs/dynamics_pretrain/model.pt]
    workdirs: [outputs/runs/dynamics_pretrain]
    expected_minutes: 20.3  # measured 2026-12-16: 1218 s, stopped by max_minutes 20 after 3266 of 4000 steps

  - name: wm_expert_noisy
    description: noisy-expert sim episodes (failures kept) for the conv world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_expert_noisy, domain: sim, noise: 0.15, episodes_per_task: 50,
           max_attempts_per_task: 50, keep_failures: true, seed: 7000, expert_max_step: 0.02}
    outputs: [outputs/data/wm_expert_noisy]
    expected_minutes: 3  # measured 2026-12-16: 151 s for the part left after a stop, beside an evaluation (68 s in all on 2026-12-15)

  - name: wm_sft_t1
    description: SFT VLA rollouts at temperature 1 (failures kept) for the conv world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_sft_t1, domain: sim, policy: outputs/runs/vla_sft/policy.pt, temperature: 1.0,
           episodes_per_task: 40, max_attempts_per_task: 40, keep_failures: true, seed: 8000}
    inputs: [outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/data/wm_sft_t1]
    expected_minutes: 7.8  # measured 2026-12-16: 466 s beside an evaluation (150 s on 2026-12-15)

  - name: wm_sft_greedy
    description: greedy SFT VLA rollouts (failures kept) for the conv world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_sft_greedy, domain: sim, policy: outputs/runs/vla_sft/policy.pt,
           episodes_per_task: 25, max_attempts_per_task: 25, keep_failures: true, seed: 9000}
    inputs: [outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/data/wm_sft_greedy]
    expected_minutes: 4.7  # measured 2026-12-16: 284 s beside an evaluation (72 s on 2026-12-15)

  - name: dynamics_conv
    description: conv U-Net world model with FiLM conditioning, from scratch on sim episodes, unroll curriculum 1-3-6-10
    module: sitcom_gym.trainers.dynamics
    config: dynamics_conv.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy]
    outputs: [outputs/runs/dynamics_conv/model.pt]
    workdirs: [outputs/runs/dynamics_conv]
    # the shipped model (this recipe, 1 thread) recorded train_seconds 3712 for its 7500 steps on 2026-12-15;
    # the machine ran the same code ~2x slower on 2026-12-16 (estimate); capped by max_minutes 150
    expected_minutes: 120

  - name: dynamics_conv_policy
    description: dynamics_conv fine-tuned over 10-step unrolls with the policy-consistency loss (the SFT VLA reads imagined frames as it reads true ones)
    module: sitcom_gym.trainers.dynamics
    config: dynamics_conv_policy.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_conv/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_conv/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_conv_policy/model.pt]
    workdirs: [outputs/runs/dynamics_conv_policy]
    expected_minutes: 52  # measured 2026-12-16 (the shipped model's run): 3000 steps in 52.1 min, 1 thread, beside one-core jobs

  - name: dynamics_conv_policy_long
    description: dynamics_conv_policy fine-tuned 3500 more steps at a lower learning rate (shipped as dynamics_finetuned.pt from 2026-12-17 to 2026-12-23; the world model of the VLA and reward stages)
    module: sitcom_gym.trainers.dynamics
    config: dynamics_conv_policy.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_conv_policy/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt,
           out_dir: outputs/runs/dynamics_conv_policy_long, lr: 1.5e-4, warmup_steps: 50, curriculum: ["10:5:3500"],
           max_minutes: 62}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_conv_policy/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_conv_policy_long/model.pt]
    workdirs: [outputs/runs/dynamics_conv_policy_long]
    expected_minutes: 43  # the shipped model's run on 2026-12-17: 3500 steps in 42.7 min, 1 thread, beside another 1-thread training

  # The shipped world model since 2026-12-23: dynamics_conv_policy_long given the arm painted at its
  # predicted state (arm_input), trained further, then given the previous step (history) and a
  # background frame. The VLA and reward stages below read dynamics_conv_policy_long, the world
  # model their shipped checkpoints were made with.
  - name: dynamics_arm_input
    description: dynamics_conv_policy_long reading the arm painted at its predicted proprio state (arm_input), 3000 steps with the pixel, state, LPIPS and policy-consistency losses
    module: sitcom_gym.trainers.dynamics
    config: dynamics_arm_input.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_conv_policy_long/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_conv_policy_long/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_arm_input/model.pt]
    workdirs: [outputs/runs/dynamics_arm_input]
    expected_minutes: 34  # 2026-12-23: 3000 steps in 33.9 min, 2 threads, the machine otherwise idle

  - name: dynamics_arm_input_long
    description: dynamics_arm_input trained 2500 more steps at a lower learning rate
    module: sitcom_gym.trainers.dynamics
    config: dynamics_arm_input.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_arm_input/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt,
           out_dir: outputs/runs/dynamics_arm_input_long, lr: 1.5e-4, curriculum: ["10:5:2500"], max_minutes: 32}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_arm_input/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_arm_input_long/model.pt]
    workdirs: [outputs/runs/dynamics_arm_input_long]
    expected_minutes: 30  # 2026-12-23: 2500 steps in 29.8 min, 2 threads, the machine otherwise idle

  - name: dynamics_history
    description: dynamics_arm_input_long also reading the previous step (history) and a background frame of the static scene (shipped as dynamics_finetuned.pt from 2026-12-23 to 2026-12-24)
    module: sitcom_gym.trainers.dynamics
    config: dynamics_history.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_arm_input_long/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_arm_input_long/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_history/model.pt]
    workdirs: [outputs/runs/dynamics_history]
    expected_minutes: 36  # 2026-12-23: 3000 steps in 36.4 min, 2 threads, the machine otherwise idle

  # The shipped world model since 2026-12-24: dynamics_history whose end-effector pose comes from a
  # proprio MLP reading the controller target's offset (fitted alone first), then trained further.
  - name: dynamics_proprio
    description: dynamics_history given a proprio MLP that predicts the end effector's pose from the state, the action, the previous step and the controller target's offset, fitted alone on 10-step state unrolls (every other weight dynamics_history's)
    module: sitcom_gym.trainers.dynamics
    config: dynamics_proprio.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_history/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_history/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_proprio/model.pt]
    workdirs: [outputs/runs/dynamics_proprio]
    expected_minutes: 7  # 2026-12-24: 12000 fit steps in 6.1 min, 2 threads, the machine otherwise idle

  - name: dynamics_proprio_joint
    description: dynamics_proprio trained 1500 more steps with every loss and every weight; shipped as dynamics_finetuned.pt
    module: sitcom_gym.trainers.dynamics
    config: dynamics_history.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    args: {init_checkpoint: outputs/runs/dynamics_proprio/model.pt, policy_loss_policy: outputs/runs/vla_sft/policy.pt,
           out_dir: outputs/runs/dynamics_proprio_joint, lr: 1.5e-4, curriculum: ["10:5:1500"], max_minutes: 20}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/dynamics_proprio/model.pt, outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/runs/dynamics_proprio_joint/model.pt]
    workdirs: [outputs/runs/dynamics_proprio_joint]
    expected_minutes: 8  # 2026-12-24: 1500 steps in 7.8 min, 2 threads, the machine otherwise idle (the shipped model's run)

  - name: vla_imagination
    description: the SFT VLA fine-tuned to act on dynamics_conv_policy_long's imagined frames as on rendered ones (self-distillation; shipped as vla_sft_imagination.pt)
    module: sitcom_gym.trainers.vla_imagination
    config: vla_imagination.yaml
    config_class: sitcom_gym.trainers.vla_imagination:VLAImaginationConfig
    args: {policy: outputs/runs/vla_sft/policy.pt, world_model: outputs/runs/dynamics_conv_policy_long/model.pt}
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy,
             outputs/runs/vla_sft/policy.pt, outputs/runs/dynamics_conv_policy_long/model.pt]
    outputs: [outputs/runs/vla_imagination/policy.pt]
    workdirs: [outputs/runs/vla_imagination]
    expected_minutes: 20  # the shipped policy's run on 2026-12-17: 04:27-04:47 UTC, 793 s of training (2 threads) + ~6 min imagining and validating

  # ---------------------------------------------------------------- learned rewards (swap these stages to change them)
  - name: reward_candidates
    description: SITCOM-EnvSim decisions of the SFT VLA on training seeds 60000-60059, candidates rendered and imagined by the conv world model (oracle replay), a random candidate executed at 1/4 of the decisions; data of the candidate ranker
    module: sitcom_gym.trainers.reward_candidates
    config_class: sitcom_gym.trainers.reward_candidates:CandidateConfig
    args: {out: outputs/data/rank_train.npz, policy: outputs/runs/vla_sft/policy.pt,
           world_model: outputs/runs/dynamics_conv_policy_long/model.pt, episodes_per_task: 60, first_seed: 60000, explore: 0.25}
    inputs: [outputs/runs/vla_sft/policy.pt, outputs/runs/dynamics_conv_policy_long/model.pt]
    outputs: [outputs/data/rank_train.npz]
    workdirs: [outputs/data/rank_train.npz.parts]
    expected_minutes: 54  # docs/history/issue-14-simulator-free-scoring.md: 54 min wall on the shared machine

  - name: reward_candidates_imagination
    description: the same decisions with the imagination-tolerant SFT VLA (vla_imagination) proposing, training seeds 61000-61059; the ranker trains on both candidate files
    module: sitcom_gym.trainers.reward_candidates
    config_class: sitcom_gym.trainers.reward_candidates:CandidateConfig
    args: {out: outputs/data/rank_train_imagination.npz, policy: outputs/runs/vla_imagination/policy.pt,
           world_model: outputs/runs/dynamics_conv_policy_long/model.pt, episodes_per_task: 60, first_seed: 61000, explore: 0.25,
           num_threads: 2}
    inputs: [outputs/runs/vla_imagination/policy.pt, outputs/runs/dynamics_conv_policy_long/model.pt]
    outputs: [outputs/data/rank_train_imagination.npz]
    workdirs: [outputs/data/rank_train_imagination.npz.parts]
    expected_minutes: 52  # the shipped ranker's data on 2026-12-17: 10:09-11:01 UTC, 2 threads

  - name: reward_ranker
    description: candidate ranker (reward="learned") on the rendered and imagined candidate sets of both reward_candidates stages; the object head of vla_imagination's VLA locates the objects
    module: sitcom_gym.trainers.reward_ranker
    config: reward_ranker.yaml
    config_class: sitcom_gym.trainers.reward_ranker:RankerTrainConfig
    args: {locator: outputs/runs/vla_imagination/policy.pt, export_path: ""}
    inputs: [outputs/data/rank_train.npz, outputs/data/rank_train_imagination.npz, outputs/runs/vla_imagination/policy.pt]
    outputs: [outputs/runs/reward_ranker/reward_ranker.pt]
    workdirs: [outputs/runs/reward_ranker]
    expected_minutes: 1.6  # the shipped ranker on 2026-12-17: 38 s of training + 46 s of features, 2 threads

  # The frame reward model (reward="learned-frame", also the reward of the CEM/MPPI planners): frame
  # regression, then a pairwise ranking loss on rendered candidate sets of its own recipe (seeds
  # 50000-50007, no world model, no exploration; its trainer reads the frames, rewards and
  # instructions of a candidate file).
  - name: frame_reward_candidates
    description: SITCOM-EnvSim candidate sets (rendered only) of the SFT VLA on training seeds 50000-50007, for the frame reward model's ranking loss
    module: sitcom_gym.trainers.reward_candidates
    config_class: sitcom_gym.trainers.reward_candidates:CandidateConfig
    args: {out: outputs/data/reward_candidates.npz, policy: outputs/runs/vla_sft/policy.pt, world_model: "",
           episodes_per_task: 8}
    inputs: [outputs/runs/vla_sft/policy.pt]
    outputs: [outputs/data/reward_candidates.npz]
    workdirs: [outputs/data/reward_candidates.npz.parts]
    expected_minutes: 5.3  # measured 2026-12-16: 315 s (32 episodes, 240 decisions) beside a 1-thread training

  - name: reward_regression
    description: reward model stage 1, frame regression of the task reward
    module: sitcom_gym.trainers.reward_model
    config: reward_model.yaml
    config_class: sitcom_gym.trainers.reward_model:RewardTrainConfig
    args: {export_path: ""}
    inputs: [outputs/data/sim_mixed, outputs/data/sim_expert]
    outputs: [outputs/runs/reward_model/reward_model.pt]
    workdirs: [outputs/runs/reward_model]
    expected_minutes: 3  # measured 2026-12-16: 179 s (--only, the machine otherwise idle)

  - name: reward_rank
    description: reward model stage 2, stage 1 fine-tuned with a pairwise ranking loss on the candidate sets
    module: sitcom_gym.trainers.reward_model
    config: reward_model_rank.yaml
    config_class: sitcom_gym.trainers.reward_model:RewardTrainConfig
    args: {export_path: ""}
    inputs: [outputs/data/sim_mixed, outputs/data/sim_expert, outputs/data/reward_candidates.npz,
             outputs/runs/reward_model/reward_model.pt]
    outputs: [outputs/runs/reward_model_rank/reward_model.pt]
    workdirs: [outputs/runs/reward_model_rank]
    expected_minutes: 2.7  # measured 2026-12-16: 162 s (--only, the machine otherwise idle)

  # ---------------------------------------------------------------- optional: a world model for one GPU
  # configs/dynamics_gpu.yaml (its header: the recipe, its size and time) and the planner-distribution
  # data it adds to the shipped line's; not run unless `--with gpu_world_model`, nothing installed from it.
  - name: wm_gpu_envsim_t1
    description: SITCOM-EnvSim's executed plans at temperature 1 (the shipped SFT VLA proposing, failures kept), for the GPU world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_gpu_envsim_t1, domain: sim, policy: outputs/runs/vla_imagination/policy.pt, planner: envsim,
           temperature: 1.0, episodes_per_task: 100, max_attempts_per_task: 100, keep_failures: true, seed: 3000}
    inputs: [outputs/runs/vla_imagination/policy.pt]
    outputs: [outputs/data/wm_gpu_envsim_t1]
    optional: gpu_world_model
    expected_minutes: 14  # estimate: 160 such episodes (temperature 2) took 5.4 min (docs/history/world-model.md)

  - name: wm_gpu_envsim_t2
    description: SITCOM-EnvSim's executed plans at temperature 2 (the shipped SFT VLA proposing, failures kept), for the GPU world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_gpu_envsim_t2, domain: sim, policy: outputs/runs/vla_imagination/policy.pt, planner: envsim,
           temperature: 2.0, episodes_per_task: 100, max_attempts_per_task: 100, keep_failures: true, seed: 4000}
    inputs: [outputs/runs/vla_imagination/policy.pt]
    outputs: [outputs/data/wm_gpu_envsim_t2]
    optional: gpu_world_model
    expected_minutes: 14  # estimate, as wm_gpu_envsim_t1

  - name: wm_gpu_wmplan_t1
    description: SITCOM-World-Model's executed plans at temperature 1 (the shipped world model imagining, oracle scoring; failures kept), for the GPU world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_gpu_wmplan_t1, domain: sim, policy: outputs/runs/vla_imagination/policy.pt,
           planner: world_model, world_model: outputs/runs/dynamics_proprio_joint/model.pt, temperature: 1.0,
           episodes_per_task: 100, max_attempts_per_task: 100, keep_failures: true, seed: 6000}
    inputs: [outputs/runs/vla_imagination/policy.pt, outputs/runs/dynamics_proprio_joint/model.pt]
    outputs: [outputs/data/wm_gpu_wmplan_t1]
    optional: gpu_world_model
    expected_minutes: 15  # estimate: 160 such episodes took 6.0 min (docs/history/world-model.md)

  - name: wm_gpu_sft_t1
    description: rollouts of the shipped SFT VLA at temperature 1 (failures kept), for the GPU world model
    module: sitcom_gym.trainers.collect
    config_class: sitcom_gym.trainers.collect:CollectConfig
    args: {out: outputs/data/wm_gpu_sft_t1, domain: sim, policy: outputs/runs/vla_imagination/policy.pt, temperature: 1.0,
           episodes_per_task: 100, max_attempts_per_task: 100, keep_failures: true, seed: 6500}
    inputs: [outputs/runs/vla_imagination/policy.pt]
    outputs: [outputs/data/wm_gpu_sft_t1]
    optional: gpu_world_model
    expected_minutes: 7  # estimate: wm_sft_t1's 160 episodes took 150 s on an idle machine

  - name: dynamics_gpu
    description: a conv world model twice as wide (5.2 M parameters) with the shipped model's inputs, trained from scratch on one GPU over a 40 000-step unroll curriculum on the shipped line's data and the four folders above
    module: sitcom_gym.trainers.dynamics
    config: dynamics_gpu.yaml
    config_class: sitcom_gym.trainers.dynamics:DynamicsTrainConfig
    inputs: [outputs/data/wm_expert_noisy, outputs/data/wm_sft_t1, outputs/data/wm_sft_greedy, outputs/data/wm_gpu_envsim_t1,
             outputs/data/wm_gpu_envsim_t2, outputs/data/wm_gpu_wmplan_t1, outputs/data/wm_gpu_sft_t1,
             outputs/runs/vla_imagination/policy.pt]
    outputs: [outputs/runs/dynamics_gpu/model.pt]
    workdirs: [outputs/runs/dynamics_gpu]
    optional: gpu_world_model
    expected_minutes: 210  # an estimate for one GPU, never run (configs/dynamics_gpu.yaml's header)

install:
  # dir: default sitcom_gym/checkpoints (the installed package's checkpoint folder)
  checkpoints:
    - name: vla_base.pt
      source: outputs/runs/vla_base/policy.pt
      loader: sitcom_gym.policies.vla:VLAPolicy.load
      metrics_log: outputs/runs/vla_base/metrics.jsonl
      description: Base compact VLA (1.7 M parameters), trained on bridge-domain expert demonstrations only.
    - name: vla_sft.pt
      source: outputs/runs/vla_dagger/policy.pt
      loader: sitcom_gym.policies.vla:VLAPolicy.load
      metrics_log: outputs/runs/vla_dagger/metrics.jsonl
      description: SFT compact VLA improved by DAgger (policy "sft", EnvSim's proposal policy), the base fine-tuned on 100 sim demonstrations, then on 500 and on its own greedy rollouts relabelled by the state-feedback expert.
    - name: vla_sft_imagination.pt
      source: outputs/runs/vla_imagination/policy.pt
      loader: sitcom_gym.policies.vla:VLAPolicy.load
      metrics_log: outputs/runs/vla_imagination/metrics.jsonl
      description: SFT compact VLA distilled onto the world model's imagined frames (policy "sft-imagination", the world model's proposal policy), the base fine-tuned on 100 sim demonstrations, then on imagined twins of rendered frames.
    - name: dynamics_base.pt
      source: outputs/runs/dynamics_pretrain/model.pt
      loader: sitcom_gym.world_model.dynamics:DynamicsModel.from_checkpoint
      description: Patch-transformer world model pretrained on bridge-domain episodes.
    - name: dynamics_finetuned.pt
      source: outputs/runs/dynamics_proprio_joint/model.pt
      loader: sitcom_gym.world_model.dynamics:DynamicsModel.from_checkpoint
      description: Conv (FiLM) world model trained on in-domain sim episodes with a multi-step unroll curriculum and the policy-consistency loss, then given the arm painted at its predicted state, the previous step, a background frame, and a proprio MLP that predicts the end effector's pose from the controller target's offset.
    - name: reward_ranker.pt
      source: outputs/runs/reward_ranker/reward_ranker.pt
      loader: sitcom_gym.planning.reward_ranker:load_reward_ranker
      metrics_log: outputs/runs/reward_ranker/metrics.jsonl
      description: Learned reward (reward="learned"), a candidate ranker on the object head's estimates and the proprio state of each candidate's final state.
    - name: reward_model.pt
      source: outputs/runs/reward_model_rank/reward_model.pt
      loader: sitcom_gym.planning.reward_model:load_reward_model
      metrics_log: outputs/runs/reward_model_rank/metrics.jsonl
      description: Frame reward model (reward="learned-frame"; frame + instruction -> task reward), regression then pairwise ranking.
