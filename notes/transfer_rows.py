"""Table I's rows of single transfer files, for a study outside the pipeline
(notes/learner.md, session 11): one line per transfer and row of Table I.

    python notes/transfer_rows.py DIR/SETTING/seedS/transfer.h5 ...

Columns: the model's algorithm, how the imagined skills were scored and ranked (the
transfer's discovery.aggregate and the model's ensemble.disagreement), and each row's
evaluations, best and mean real forward return (m) and repertoire size, as stored."""
import sys

from daqd import h5

print("| transfer | model | scored | ranked | row | evaluations | best return | mean return | size |")
print("|---|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    content = h5.read_file(path, "daqd.transfer")
    model = content.config["model_config"]
    for row, v in h5.attr_json(content.attrs, "summary").items():
        mean = "-" if v["mean_return"] is None else f"{v['mean_return']:.3f}"
        size = "-" if v["repertoire_size"] is None else v["repertoire_size"]
        print(f"| {path} | {model.get('algo')} (seed {content.seed}) | {content.config['discovery']['aggregate']} "
              f"| {model.get('ensemble', {}).get('disagreement', 'state')} | {row} | {v['evaluations']} "
              f"| {v['best_return']:.3f} | {mean} | {size} |")
