$schema: "https://json-schema.org/draft/2020-12/schema"
title: daqd workflow configuration
description: >-
  config.yaml merged with any --configfile. Every mapping is closed
  (additionalProperties: false) so that a misspelt key stops the workflow with a message
  naming it. Keys that a stage passes to the daqd CLI (sim, archive, discovery, ensemble,
  training, direct, navigation.trial) mirror the typed configs of the package; keys left out
  take the package's (paper) defaults.
type: object
additionalProperties: false
required: [seeds, workers, sim, tasks, discovery, ensemble, training, direct,
           sample_efficiency, continual, navigation]

$defs:
  pos_int: {type: integer, minimum: 1}
  nonneg_int: {type: integer, minimum: 0}
  pos_number: {type: number, exclusiveMinimum: 0}
  nonneg_number: {type: number, minimum: 0}
  fraction: {type: number, minimum: 0, maximum: 1}
  hidden_layers:
    type: array
    minItems: 1
    items: {$ref: "#/$defs/pos_int"}

  sim:
    description: SimConfig of daqd.hexapod.sim (shared by every simulator stage).
    type: object
    additionalProperties: false
    properties:
      physics_step: {$ref: "#/$defs/pos_number", description: pybullet time step (s)}
      control_dt: {$ref: "#/$defs/pos_number", description: control period (s)}
      settle_s: {$ref: "#/$defs/nonneg_number", description: settling time before the gait (s)}
      drop_height: {$ref: "#/$defs/nonneg_number", description: initial base height (m)}
      episode_steps: {$ref: "#/$defs/pos_int", description: control steps per episode}
      friction: {$ref: "#/$defs/nonneg_number"}
      solver_iterations: {$ref: "#/$defs/pos_int"}
      gravity: {$ref: "#/$defs/nonneg_number", description: magnitude (m/s^2)}

  archive:
    description: ArchiveConfig of daqd.qd.archive (unstructured archive).
    type: object
    additionalProperties: false
    properties:
      l: {$ref: "#/$defs/pos_number", description: novelty distance threshold (descriptor units)}
      eps: {$ref: "#/$defs/fraction", description: epsilon-dominance slack}
      k: {$ref: "#/$defs/pos_int", description: neighbours of the novelty score}

  discovery:
    description: DiscoveryConfig of daqd.qd.discovery.
    type: object
    additionalProperties: false
    properties:
      init_batch: {$ref: "#/$defs/pos_int"}
      init_threshold: {$ref: "#/$defs/nonneg_int"}
      batch_size: {$ref: "#/$defs/pos_int"}
      iso_sigma: {$ref: "#/$defs/nonneg_number"}
      line_sigma: {$ref: "#/$defs/nonneg_number"}
      min_imagined_additions: {$ref: "#/$defs/pos_int"}
      max_imagined_generations:
        description: cap on imagined generations per DA-QD iteration (the authors had none)
        $ref: "#/$defs/pos_int"
      stop_on_empty_imagination: {type: boolean}
      aggregate: {enum: [member0, mean]}

  ensemble:
    description: EnsembleConfig of daqd.models.ensemble (DA-QD dynamics model).
    type: object
    additionalProperties: false
    properties:
      members: {$ref: "#/$defs/pos_int"}
      hidden: {$ref: "#/$defs/hidden_layers"}
      logstd_min: {type: number}
      logstd_max: {type: number}
      weight_decay:
        description: per layer (hidden layers + output)
        type: array
        minItems: 1
        items: {$ref: "#/$defs/nonneg_number"}

  training:
    description: TrainingConfig of daqd.models.training.
    type: object
    additionalProperties: false
    properties:
      lr: {$ref: "#/$defs/pos_number"}
      batch_size: {$ref: "#/$defs/pos_int", description: per member}
      holdout_fraction: {$ref: "#/$defs/fraction"}
      holdout_max: {$ref: "#/$defs/pos_int"}
      patience: {$ref: "#/$defs/pos_int", description: epochs below min_improvement before stopping}
      min_improvement: {$ref: "#/$defs/nonneg_number", description: relative holdout-loss improvement}
      max_steps: {$ref: "#/$defs/pos_int"}
      train_every_iterations: {$ref: "#/$defs/pos_int"}
      train_every_evals: {$ref: "#/$defs/pos_int"}

  direct:
    description: DirectConfig of daqd.models.direct (M-QD surrogate).
    type: object
    additionalProperties: false
    properties:
      hidden: {$ref: "#/$defs/pos_int"}
      lr: {$ref: "#/$defs/pos_number"}
      batch_size: {$ref: "#/$defs/pos_int"}
      holdout_fraction: {$ref: "#/$defs/fraction"}
      patience: {$ref: "#/$defs/pos_int"}
      min_improvement: {$ref: "#/$defs/nonneg_number"}
      max_steps: {$ref: "#/$defs/pos_int"}
      train_every_iterations: {$ref: "#/$defs/pos_int"}
      train_every_evals: {$ref: "#/$defs/pos_int"}

  navigation_trial:
    description: >-
      NavigationConfig of daqd.navigation.rte, without damage and world (the workflow's
      navigation.damages / navigation.worlds, one job each) and sim (the top-level sim).
    type: object
    additionalProperties: false
    properties:
      maze: {type: string, minLength: 1, description: a shipped map name (default, open) or a map file}
      max_actions: {$ref: "#/$defs/pos_int"}
      zero_posture_s: {$ref: "#/$defs/nonneg_number", description: zero-controller time after each skill (s)}
      robot_radius: {$ref: "#/$defs/pos_number", description: the planner's robot disc (m)}
      failure_on: {enum: [contact, geometry]}
      gp:
        description: GPConfig of daqd.navigation.gp
        type: object
        additionalProperties: false
        properties:
          signal_var: {$ref: "#/$defs/pos_number"}
          length_scale: {$ref: "#/$defs/pos_number"}
          noise_var: {$ref: "#/$defs/pos_number"}
      mcts:
        description: MCTSConfig of daqd.navigation.mcts
        type: object
        additionalProperties: false
        properties:
          iterations: {type: integer, minimum: 2, description: per tree}
          trees: {$ref: "#/$defs/pos_int", description: root-parallel trees}
          c: {$ref: "#/$defs/nonneg_number", description: UCT exploration constant}
          action_widening: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          outcome_widening: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          gamma: {type: number, exclusiveMinimum: 0, maximum: 1}
          rollout_depth: {$ref: "#/$defs/nonneg_int"}
          heuristic_samples: {$ref: "#/$defs/pos_int"}
          merge_distance: {$ref: "#/$defs/nonneg_number"}
          merge_angle: {$ref: "#/$defs/nonneg_number"}
          goal_reward: {type: number}
          collision_reward: {type: number}
          max_displacement: {$ref: "#/$defs/pos_number", description: clip of sampled dx, dy (m)}
          noise: {enum: [std, var]}

properties:
  seeds:
    description: replications; every experiment runs once per seed
    type: array
    minItems: 1
    uniqueItems: true
    items: {$ref: "#/$defs/nonneg_int"}
  workers:
    description: threads (simulator processes) of each discovery/transfer job
    $ref: "#/$defs/pos_int"
  sim: {$ref: "#/$defs/sim"}
  tasks:
    type: object
    additionalProperties: false
    required: [omni, forward]
    properties:
      omni:
        type: object
        additionalProperties: false
        required: [archive]
        properties: {archive: {$ref: "#/$defs/archive"}}
      forward:
        type: object
        additionalProperties: false
        required: [archive]
        properties: {archive: {$ref: "#/$defs/archive"}}
  discovery: {$ref: "#/$defs/discovery"}
  ensemble: {$ref: "#/$defs/ensemble"}
  training: {$ref: "#/$defs/training"}
  direct: {$ref: "#/$defs/direct"}

  sample_efficiency:
    description: Fig. 3 (omni task)
    type: object
    additionalProperties: false
    required: [algorithms, budget, repertoire_figure]
    properties:
      algorithms:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [random, qd, mqd, daqd]}
      budget:
        description: real evaluations per algorithm
        type: object
        additionalProperties: false
        required: [random, qd, mqd, daqd]
        properties:
          random: {$ref: "#/$defs/pos_int"}
          qd: {$ref: "#/$defs/pos_int"}
          mqd: {$ref: "#/$defs/pos_int"}
          daqd: {$ref: "#/$defs/pos_int"}
      repertoire_figure:
        type: object
        additionalProperties: false
        required: [algorithm, seed]
        properties:
          algorithm: {enum: [random, qd, mqd, daqd]}
          seed: {$ref: "#/$defs/nonneg_int"}

  continual:
    description: Table I (forward task)
    type: object
    additionalProperties: false
    required: [imagined, few_shot, qd_equivalent, qd_upper]
    properties:
      imagined: {$ref: "#/$defs/pos_int", description: imagined rollouts}
      few_shot: {$ref: "#/$defs/pos_int"}
      qd_equivalent:
        description: "`imagined` (= the imagined repertoire size, per seed) or a number of evaluations"
        oneOf: [{const: imagined}, {$ref: "#/$defs/pos_int"}]
      qd_upper: {$ref: "#/$defs/pos_int"}

  navigation:
    description: Fig. 5 (RTE in a maze)
    type: object
    additionalProperties: false
    required: [repertoires, qd_snapshot, damages, worlds, trial]
    properties:
      repertoires:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [daqd, qd, qd_upper]}
      qd_snapshot:
        description: B of QD@B (real evaluations); null = sample_efficiency.budget.daqd
        oneOf: [{$ref: "#/$defs/pos_int"}, {type: "null"}]
      damages:
        type: array
        minItems: 1
        uniqueItems: true
        items:
          oneOf: [{const: none}, {type: integer, minimum: 0, maximum: 5}]
      worlds:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [sim, reality-gap]}
      trial: {$ref: "#/$defs/navigation_trial"}
