"""Judge strategies exactly: a learned one, the paper's learner and the optimum.

python examples/02_evaluate.py     # about 15 s
"""

import sbc

optimum = sbc.solve(tls=3)  # value iteration over all 11,664 states
for name, kw in [
    ("one agent (SBC)", {"agents": "single"}),
    ("c agents (SBC)", {"agents": "multi"}),
    ("c agents (the paper's)", {"agents": "multi", "management": "paper"}),
]:
    ev = sbc.evaluate(sbc.learn(tls=3, seed=1, **kw))  # exact policy evaluation
    print(f"{name:24s} success {ev.success_probability:.6f}  gap {100 * ev.gap:.4f} %")
print(f"optimum: {optimum:.4f} cycles per module")
