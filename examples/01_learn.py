"""Learn the paper's 3-TL cell with three agents and save the control model.

python examples/01_learn.py        # writes sbc-examples/cm.json (about 10 s)
"""

from pathlib import Path

import sbc

out = Path("sbc-examples")
out.mkdir(exist_ok=True)
cm = sbc.learn(tls=3, agents="multi", seed=1, progress=True)
cm.save(out / "cm.json")  # the same bytes as: sbc learn --tls 3 --agents multi --seed 1
ev = sbc.evaluate(cm)
print(f"mean cycles {ev.mean_cycles:.4f}, optimum {ev.optimum:.4f}, gap {100 * ev.gap:.4f} %")
print(f"written: {out / 'cm.json'}")
