# Pictures of skills: an animated sheet of the repertoire figure's run (the best skill and
# the ones farthest apart in descriptor space) and one navigation replay per repertoire
# type (the first damage, world and the figure's seed). Built by `snakemake -c2`, not by
# results/table1.csv.


rule render_skills:
    input:
        run=omni_run(config["sample_efficiency"]["repertoire_figure"]["algorithm"], FIGURE_SEED),
        code=stage_sources("render"),
    output:
        gif=report(
            "results/figures/skills_omni.gif",
            caption="../report/skills_omni.rst",
            category="Skills",
        ),
    log:
        "logs/render/skills_omni.log",
    benchmark:
        "benchmarks/render/skills_omni.tsv"
    conda:
        "../envs/daqd.yaml"
    threads: 1
    params:
        config_json=to_json(config.get("render", {})),
    shell:
        "daqd render {input.run} --out {output.gif} --config-json {params.config_json:q} --no-progress"
        " > {log} 2>&1"


rule render_navigation:
    input:
        trial=replay_trial,
        run=replay_repertoire,
        code=stage_sources("render"),
    output:
        gif=report(
            "results/figures/navigation_replay_{repertoire}.gif",
            caption="../report/navigation_replay.rst",
            category="Fig. 5: navigation",
            subcategory="replays",
        ),
    log:
        "logs/render/navigation_replay_{repertoire}.log",
    benchmark:
        "benchmarks/render/navigation_replay_{repertoire}.tsv"
    wildcard_constraints:
        repertoire="|".join(NAV_REPERTOIRES),
    conda:
        "../envs/daqd.yaml"
    threads: 1
    params:
        snapshot=repertoire_snapshot,
        # only the replay's section: a change to the skill sheet's size reruns no replay
        config_json=to_json({"replay": config.get("render", {}).get("replay", {})}),
    shell:
        "daqd render {input.trial} --repertoire {input.run}{params.snapshot} --out {output.gif}"
        " --config-json {params.config_json:q} > {log} 2>&1"
