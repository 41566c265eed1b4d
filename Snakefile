# Dynamics-Aware Quality-Diversity (Lim et al., ICRA 2022): the experiments as one DAG.
#
#   snakemake -c2 results/table1.csv      # Table I (continual acquisition)
#   snakemake -c2                         # every table and figure
#   snakemake -c2 --configfile workflow/presets/smoke.yaml     # everything in minutes
#   snakemake --configfile workflow/presets/paper.yaml --workflow-profile workflow/profiles/slurm
#   snakemake --report results/report.html
#
# Rules live in workflow/rules/*.smk; every stage calls the `daqd` CLI (pip install -e .).

from snakemake.utils import min_version

min_version("9.0")


configfile: "config.yaml"


report: "workflow/report/workflow.rst"


# validates the config against workflow/schemas/config.schema.yaml first
include: "workflow/rules/common.smk"
include: "workflow/rules/discovery.smk"
include: "workflow/rules/transfer.smk"
include: "workflow/rules/navigation.smk"
include: "workflow/rules/aggregate.smk"
include: "workflow/rules/render.smk"


rule all:
    default_target: True
    localrule: True
    input:
        rules.table1.output.csv,
        rules.sample_efficiency.output.csv,
        rules.sample_efficiency_ratio.output.csv if MODEL_BASED else [],
        rules.navigation_table.output.csv,
        rules.plot_sample_efficiency.output.png,
        rules.plot_repertoire.output.png,
        rules.plot_navigation.output.png,
        rules.plot_navigation_paths.output.png,
        rules.plot_model_accuracy.output.png if MODEL_BASED else [],
        rules.plot_model_check.output.png if MODEL_BASED else [],
        rules.render_skills.output.gif,
        expand(rules.render_navigation.output.gif, repertoire=NAV_REPERTOIRES),
