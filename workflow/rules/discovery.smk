# Skill discovery: the omni task for Fig. 3 (random / QD / M-QD / DA-QD), and the QD
# baselines of Table I on the forward task. One job = one algorithm x one seed.


rule discover:
    """Model-free and M-QD baselines on the omni task. The QD run also stores the QD@B
    snapshot that navigation uses (and its final archive is QD@upper)."""
    input:
        code=lambda wc: stage_sources("discover_model" if wc.algo == "mqd" else "discover"),
    output:
        run="results/discovery/omni/{algo}/seed{seed}/run.h5",
    log:
        "logs/discover/omni_{algo}_seed{seed}.log",
    benchmark:
        "benchmarks/discover/omni_{algo}_seed{seed}.tsv"
    wildcard_constraints:
        algo=r"random|qd|mqd",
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


rule discover_daqd:
    """DA-QD on the omni task: the repertoire of Fig. 3 and the dynamics model reused by
    Table I (transfer)."""
    input:
        code=stage_sources("discover_model"),
    output:
        run="results/discovery/omni/daqd/seed{seed}/run.h5",
        model="results/discovery/omni/daqd/seed{seed}/model.h5",
    log:
        "logs/discover/omni_daqd_seed{seed}.log",
    benchmark:
        "benchmarks/discover/omni_daqd_seed{seed}.tsv"
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    resources:
        mem_mb=lambda wc, attempt: 4000 * attempt,
    params:
        budget=BUDGET["daqd"],
        config_json=to_json(discovery_config("omni", "daqd")),
    shell:
        "daqd discover --task omni --algo daqd --budget {params.budget}"
        " --seed {wildcards.seed} --workers {threads}"
        " --out {output.run} --model-out {output.model}"
        " --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"


rule discover_forward:
    """QD on the forward task: QD (Equivalent) and QD (Upp. Baseline) of Table I."""
    input:
        unpack(forward_inputs),
        code=stage_sources("discover"),
    output:
        run="results/discovery/forward/{baseline}/seed{seed}/run.h5",
    log:
        "logs/discover/forward_{baseline}_seed{seed}.log",
    benchmark:
        "benchmarks/discover/forward_{baseline}_seed{seed}.tsv"
    wildcard_constraints:
        baseline=r"qd_equivalent|qd_upper",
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
