# quadsitl default configuration, in ROS 2 parameter-file format: one section per node
# (`<node>: ros__parameters: ...`), plus `run` (the launcher), `vehicle` (shared by every
# node) and `training` (`quad train`). This file holds the sections quad_bringup owns; each
# core ships its own as package data, and the resolver (quad_bringup.config.default_config)
# assembles them in this order:
#   run                          this file
#   vehicle, plant               quad_plant/quad_plant/config/defaults.yaml (Tables 1-2)
#   controller                   quad_smc/quad_smc/config/defaults.yaml (Table 3)
#   smo, mlnn, shlnn, ekf        quad_observers/quad_observers/config/defaults.yaml (Table 3)
#   training                     this file
# `quad fly --set SECTION.KEY.SUBKEY=VALUE` addresses any value of them; named
# configurations in this folder are overlays on the assembled defaults and may only change
# keys that exist there. Values are the paper's (Akhtar et al. 2024, Tables 1-3) unless a
# comment says otherwise; see docs/configuration.md and docs/paper-decisions.md.
run:
  ros__parameters:
    case: A                     # parameter case of the *plant* (Table 2): A, B or C
    seed: 1                     # one seed; every random source draws its own stream from it
    duration_s: 100.0           # flight length (reference: climb to 15 m by 50 s, return by 100 s)
    rate_hz: 200.0              # step rate of the graph (dt = 1/rate)
    mode: lockstep              # lockstep | realtime
    # Which nodes share a process (docs/protocol.md "Process layout"): composed (every node
    # in one container process, one executor), processes (one per node), or groups
    # "plant,controller;smo;recorder". Never changes a number; composed is the measured
    # faster one on 2 cores (docs/results.md "Process layouts").
    layout: composed
    # Injected faults (docs/protocol.md "Injected faults"): [{node: smo, at_s: 6.0, kind: silent}];
    # kinds silent, nan, stall (for_s: how long its callback blocks; default 1 s), freeze
    faults: []
    timeout_s: 2.0              # wall time the plant waits for a node before dropping it (lockstep)
    startup_timeout_s: 30.0     # wall time allowed for discovery and matching before step 0
    recorder_window_steps: 100  # the plant runs at most this many steps ahead of the recorder
    realtime:                   # realtime mode only (docs/protocol.md "Realtime"); in steps of 1/rate_hz
      # QoS deadline and liveliness lease of the estimate topics (offered by each observer,
      # requested by the controller): the feedback observer missing either is replaced at
      # the next step boundary. Measured: docs/protocol.md "Realtime".
      deadline_steps: 5
      lease_steps: 40
      deadline_grace_steps: 600 # the first 3 s (start-up jitter) a missed deadline does not fall back; liveliness does
      max_catch_up_steps: 10    # plant: missed timer periods stepped back-to-back up to this many; beyond, sim time slips
      # plant: no new command for this long (a silent controller) ends the flight, aborted;
      # measured with the last command held: tilt 0.5 rad after 270-290 steps, diverged after 420-440
      command_hold_limit_steps: 100
      max_gap_steps: 20         # observer: steps skipped beyond this reset the core instead of one long step
    observers: [mlnn, shlnn, ekf, smo]   # observer nodes to start (+ the truth oracle if `truth_oracle`)
    observer_classes: {}        # name -> MODULE:CLASS for observers that are not built in
    truth_oracle: false         # also start the diagnostic `truth` observer
    replay_source: ''           # set by `quad replay`: the bag the plant node plays instead of flying

training:
  ros__parameters:
    # `quad train`: offline training data and back-propagation (see bringup train.py).
    # Case-A in-process flights; seeds in [1000000, 2000000) are reserved for training, and
    # [2000000, 3000000) for `quad tune`: both are refused as run seeds, so every evaluation
    # is out of sample (docs/configuration.md "Seeds").
    case: A
    seeds: [1000001, 1000002, 1000003, 1000004, 1000005, 1000006, 1000007, 1000008]
    validation_seeds: [1000009]
    duration_s: 100.0
    feedback: smo               # observer flying the data flights (realistic, noisy U)
    # Excitation: each flight draws its own reference (uniform in these ranges) and wind gain.
    excitation:
      xy_step_m: [-2.0, 2.0]
      climb_to_m: [5.0, 20.0]
      climb_s: [30.0, 60.0]
      return_xy_at_s: [20.0, 60.0]
      wind_gain: [0.0, 1.0]
    # KIND/INPUT_SET/MODEL_PRIOR entries to train (the configured ones must be among them)
    variants: [mlnn/paper/nominal, shlnn/paper/nominal, mlnn/paper/none, shlnn/paper/none,
               mlnn/state/none, mlnn/controls/nominal]
    target_filter_hz: 0.0       # low-pass of the acceleration target (0: the raw one-step target)
    epochs: 30                  # round 0: teacher-forced error inputs
    closed_loop_rounds: 0       # then rounds adding the inputs the observer itself produces
    round_epochs: 10
    batch_size: 256
    learning_rate: 0.003
    init_seed: 7
    small:                      # `quad train --small`: a quick recipe for tests
      seeds: [1000001, 1000002]
      validation_seeds: [1000009]
      duration_s: 20.0
      epochs: 3
      variants: [mlnn/paper/nominal, shlnn/paper/nominal]
