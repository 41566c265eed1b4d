# Continual acquisition (Table I): QD in imagination on the forward task with an omni
# dynamics model (of each DA-QD of Fig. 3), evaluation of the imagined repertoire, 0-shot
# and few-shot.


rule transfer:
    input:
        model=PATH.model,
        code=stage_sources("transfer"),
    output:
        transfer=PATH.transfer,
    log:
        "logs/transfer/{algo}_seed{seed}.log",
    benchmark:
        "benchmarks/transfer/{algo}_seed{seed}.tsv"
    wildcard_constraints:
        algo=_one_of(MODEL_WRITERS),
    conda:
        "../envs/daqd.yaml"
    threads: WORKERS
    resources:
        mem_mb=lambda wc, attempt: 4000 * attempt,
    params:
        imagined=CONTINUAL["imagined"],
        config_json=to_json(transfer_config()),
    shell:
        "daqd transfer --model {input.model} --imagined {params.imagined}"
        " --seed {wildcards.seed} --workers {threads} --out {output.transfer}"
        " --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"
