"""Judge strategies exactly: a learned one, the paper's learner and the optimum.

python examples/02_evaluate.py     # about 8 s after 01_learn.py (which it reuses)
"""

from pathlib import Path

import sbc

optimum = sbc.solve(tls=3)  # value iteration over all 11,664 states
cm_file = Path("sbc-examples/cm.json")  # 01_learn.py's c agents (learned again if missing)
learned = {
    "one agent (SBC)": sbc.learn(tls=3, seed=1, agents="single"),
    "c agents (SBC)": sbc.load(cm_file)
    if cm_file.exists()
    else sbc.learn(tls=3, seed=1, agents="multi"),
    "c agents (the paper's)": sbc.learn(tls=3, seed=1, agents="multi", management="paper"),
}
for name, cm in learned.items():
    ev = sbc.evaluate(cm)  # exact policy evaluation
    print(f"{name:24s} success {ev.success_probability:.6f}  gap {100 * ev.gap:.4f} %")
print(f"optimum: {optimum:.4f} cycles per module")
