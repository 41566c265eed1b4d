# Continual acquisition (Table I): QD in imagination on the forward task with the DA-QD
# omni dynamics model, evaluation of the imagined repertoire, 0-shot and few-shot.


rule transfer:
    input:
        model=lambda wc: daqd_model(wc.seed),
        code=stage_sources("transfer"),
    output:
        transfer=PATH.transfer,
    log:
        "logs/transfer/seed{seed}.log",
    benchmark:
        "benchmarks/transfer/seed{seed}.tsv"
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
