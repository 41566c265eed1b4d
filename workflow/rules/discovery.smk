# Skill discovery: the omni task for Fig. 3 (every algorithm of the registry
# daqd.algorithms listed in sample_efficiency.algorithms), and the QD baselines of
# Table I on the forward task. One job = one algorithm x one seed.


rule discover:
    """Every omni algorithm that trains no model (random, QD, MAP-Elites, ...).
    The QD run also stores the QD@B snapshot that navigation uses (and its final archive
    is QD@upper)."""
    input:
        code=lambda wc: stage_sources("discover", wc.algo),
    output:
        run=PATH.omni_run,
    log:
        "logs/discover/omni_{algo}_seed{seed}.log",
    benchmark:
        "benchmarks/discover/omni_{algo}_seed{seed}.tsv"
    wildcard_constraints:
        algo=_one_of(set(ALGORITHMS) - set(MODEL_FILES)),
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    resources:
        mem_mb=lambda wc, attempt: 2000 * attempt,
    params:
        budget=lambda wc: BUDGET[wc.algo],
        snapshots=lambda wc: omni_snapshot_args(wc.algo),
        config_json=lambda wc: to_json(discovery_config("omni", wc.algo)),
    shell:
        "daqd discover --task omni --algo {wildcards.algo} --budget {params.budget}"
        " --seed {wildcards.seed} --workers {threads} {params.snapshots}"
        " --out {output.run} --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"


rule discover_model:
    """A model-based algorithm on the omni task (M-QD, DA-QD, the invariant DA-QD): the
    repertoire of Fig. 3 and the model, kept at the model-check counts too (a DA-QD's
    dynamics model is reused by Table I's transfer)."""
    input:
        code=lambda wc: stage_sources("discover", wc.algo),
    output:
        run=PATH.omni_run,
        model=PATH.model,
    log:
        "logs/discover/omni_{algo}_seed{seed}.log",
    benchmark:
        "benchmarks/discover/omni_{algo}_seed{seed}.tsv"
    wildcard_constraints:
        algo=_one_of(MODEL_FILES),
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    resources:
        mem_mb=lambda wc, attempt: 4000 * attempt,
    params:
        budget=lambda wc: BUDGET[wc.algo],
        snapshots=lambda wc: omni_snapshot_args(wc.algo),
        config_json=lambda wc: to_json(discovery_config("omni", wc.algo)),
    shell:
        "daqd discover --task omni --algo {wildcards.algo} --budget {params.budget}"
        " --seed {wildcards.seed} --workers {threads} {params.snapshots}"
        " --out {output.run} --model-out {output.model}"
        " --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"


rule discover_forward:
    """QD on the forward task: QD (Equivalent) and QD (Upp. Baseline) of Table I."""
    input:
        unpack(forward_inputs),
        code=stage_sources("discover", "qd"),
    output:
        run=PATH.forward_run,
    log:
        "logs/discover/forward_{baseline}_seed{seed}.log",
    benchmark:
        "benchmarks/discover/forward_{baseline}_seed{seed}.tsv"
    wildcard_constraints:
        baseline=_one_of(FORWARD_BASELINES),
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    resources:
        mem_mb=lambda wc, attempt: 2000 * attempt,
    params:
        budget=forward_budget_args,
        config_json=to_json(discovery_config("forward", "qd")),
    shell:
        "daqd discover --task forward --algo qd {params.budget}"
        " --seed {wildcards.seed} --workers {threads}"
        " --out {output.run} --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"


rule model_check:
    """A run's model on offspring it did not choose (daqd model-check): error,
    amplification, equivariance (a dynamics model's), at every model snapshot of the run."""
    input:
        run=PATH.omni_run,
        model=PATH.model,
        code=stage_sources("model_check"),
    output:
        csv=PATH.model_check,
    log:
        "logs/model_check/{algo}_seed{seed}.log",
    benchmark:
        "benchmarks/model_check/{algo}_seed{seed}.tsv"
    wildcard_constraints:
        algo=_one_of(MODEL_FILES),
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    params:
        offspring=MODEL_CHECK["offspring"],
    shell:
        "daqd model-check --model {input.model} --run {input.run} --offspring {params.offspring}"
        " --workers {threads} --out {output.csv} > {log} 2>&1"
