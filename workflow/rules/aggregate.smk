# Tables and figures. Cheap, single-threaded, run on the submit host under SLURM.


rule table1:
    """Table I: one row per line of the paper's table and dynamics model, medians and
    quartiles over seeds."""
    input:
        transfer=expand(PATH.transfer, algo=TABLE1_MODELS, seed=SEEDS),
        qd_equivalent=expand(PATH.forward_run, baseline=equivalent_baselines(), seed=SEEDS),
        qd_upper=expand(PATH.forward_run, baseline="qd_upper", seed=SEEDS),
        code=stage_sources("aggregate"),
    output:
        csv=report(
            "results/table1.csv",
            caption="../report/table1.rst",
            category="Table I: continual acquisition",
        ),
        md="results/table1.md",
        long="results/table1_long.csv",
    log:
        "logs/aggregate/table1.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd aggregate table1 --transfer {input.transfer}"
        " --qd-equivalent {input.qd_equivalent} --qd-upper {input.qd_upper}"
        " --out {output.csv} > {log} 2>&1"


rule sample_efficiency:
    """Fig. 3 data: repertoire size and QD score against real evaluations."""
    input:
        runs=expand(PATH.omni_run, algo=OMNI_ALGOS, seed=SEEDS),
        code=stage_sources("aggregate"),
    output:
        csv="results/sample_efficiency.csv",
        md="results/sample_efficiency.md",
        final="results/sample_efficiency_final.csv",
    log:
        "logs/aggregate/sample_efficiency.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd aggregate sample-efficiency --runs {input.runs} --out {output.csv} > {log} 2>&1"


rule sample_efficiency_ratio:
    """The paper's headline as a result: the real evaluations QD (same seed) needs to
    match each M-QD / DA-QD run, divided by that run's budget."""
    input:
        runs=model_based_runs(),
        qd=expand(PATH.omni_run, algo="qd", seed=SEEDS),
        code=stage_sources("aggregate"),
    output:
        csv="results/sample_efficiency_ratio.csv",
        md="results/sample_efficiency_ratio.md",
    log:
        "logs/aggregate/sample_efficiency_ratio.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd aggregate sample-efficiency-ratio --runs {input.runs} {input.qd} --out {output.csv} > {log} 2>&1"


rule navigation_table:
    """Fig. 5 data: one row per navigation trial."""
    input:
        trials=navigation_trials(),
        code=stage_sources("aggregate"),
    output:
        csv="results/navigation.csv",
        md="results/navigation.md",
    log:
        "logs/aggregate/navigation.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd aggregate navigation --trials {input.trials} --out {output.csv} > {log} 2>&1"


rule plot_sample_efficiency:
    input:
        csv=rules.sample_efficiency.output.csv,
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/sample_efficiency.png",
            caption="../report/sample_efficiency.rst",
            category="Fig. 3: sample efficiency",
        ),
    log:
        "logs/plot/sample_efficiency.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot sample-efficiency --csv {input.csv} --out {output.png} > {log} 2>&1"


rule plot_repertoire:
    input:
        run=omni_run(config["sample_efficiency"]["repertoire_figure"]["algorithm"], FIGURE_SEED),
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/repertoire_omni.png",
            caption="../report/repertoire_omni.rst",
            category="Fig. 3: sample efficiency",
        ),
    log:
        "logs/plot/repertoire_omni.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot repertoire --run {input.run} --out {output.png} > {log} 2>&1"


rule plot_navigation:
    input:
        csv=rules.navigation_table.output.csv,
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/navigation.png",
            caption="../report/navigation.rst",
            category="Fig. 5: navigation",
        ),
    log:
        "logs/plot/navigation.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot navigation --csv {input.csv} --out {output.png} > {log} 2>&1"


rule plot_navigation_paths:
    """Fig. 5B: the median trial of each repertoire drawn in the maze."""
    input:
        csv=rules.navigation_table.output.csv,
        trials=navigation_trials(),
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/navigation_paths.png",
            caption="../report/navigation_paths.rst",
            category="Fig. 5: navigation",
        ),
    log:
        "logs/plot/navigation_paths.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot navigation-paths --csv {input.csv} --out {output.png} > {log} 2>&1"


rule plot_model_accuracy:
    """Predicted vs real outcomes of the skills the models chose, and the error per
    training call (DA-QD beside M-QD)."""
    input:
        runs=model_based_runs(),
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/model_accuracy.png",
            caption="../report/model_accuracy.rst",
            category="Fig. 3: sample efficiency",
        ),
    log:
        "logs/plot/model_accuracy.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot model-accuracy --runs {input.runs} --out {output.png} > {log} 2>&1"


rule plot_model_check:
    """Error on unselected skills against the evaluations each model had seen."""
    input:
        csvs=model_checks(),
        code=stage_sources("plot"),
    output:
        png=report(
            "results/figures/model_check.png",
            caption="../report/model_check.rst",
            category="Fig. 3: sample efficiency",
        ),
    log:
        "logs/plot/model_check.log",
    localrule: True
    conda:
        "../envs/daqd.yaml"
    threads: 1
    shell:
        "daqd plot model-check --csvs {input.csvs} --out {output.png} > {log} 2>&1"
