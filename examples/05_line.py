"""Strategies side by side on the production line (the discrete-event model).

python examples/05_line.py   # about 20 s

The learned strategy of 01_learn.py (learned again here if it is missing), the greedy
rule and the time-optimal strategy meet the same parts for an 8-hour shift; the
line turns each robot cycle into seconds with the process model's planned task times.
"""

from pathlib import Path

import sbc

cm_file = Path("sbc-examples/cm.json")
if not cm_file.exists():
    cm_file.parent.mkdir(exist_ok=True)
    sbc.learn(tls=3, agents="multi", seed=1).save(cm_file)
sim = sbc.simulate([cm_file], strategies=["greedy", "time-optimal"], hours=8, seed=1, record=True)
for label, _ in sim.runs:
    print(
        f"{label:>13}: {sim.figures[label + '.modules']} modules, "
        f"{sim.figures[label + '.seconds_per_module']:.1f} "
        f"± {sim.figures[label + '.seconds_per_module_ci95']:.1f} s per module "
        f"(the exact model: {sim.figures[label + '.model_seconds_per_module']:.1f} s)"
    )
Path("sbc-examples/line.png").write_bytes(sim.png())
print("plot: sbc-examples/line.png")
