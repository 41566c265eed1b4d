# Navigation (Fig. 5): RTE (GP + MCTS) in a maze with each repertoire, intact or with a
# leg removed, in the nominal simulator or the perturbed "reality-gap" world.


rule navigate:
    input:
        run=repertoire_run,
        code=stage_sources("navigate"),
    output:
        trial=PATH.trial,
    log:
        "logs/navigate/{repertoire}_{damage}_{world}_seed{seed}.log",
    benchmark:
        "benchmarks/navigate/{repertoire}_{damage}_{world}_seed{seed}.tsv"
    conda:
        "../envs/daqd.yaml"
    threads: 1
    resources:
        mem_mb=lambda wc, attempt: 2000 * attempt,
    params:
        snapshot=repertoire_snapshot,
        config_json=to_json(navigation_config()),
    shell:
        "daqd navigate --repertoire {input.run}{params.snapshot}"
        " --damage {wildcards.damage} --world {wildcards.world} --seed {wildcards.seed}"
        " --out {output.trial} --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"
