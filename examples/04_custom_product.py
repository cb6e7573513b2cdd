"""Your own product: a TOML file with parts and precedence rules.

python examples/04_custom_product.py   # about 10 s
"""

from pathlib import Path

import sbc

product = Path("sbc-examples/bracket.toml")
product.parent.mkdir(exist_ok=True)
product.write_text(
    """[product]
name = "bracket"
rules = ["2 after 1", "3 after 1", "4 after all"]

[[parts]]
number = 1
name = "base plate"

[[parts]]
number = 2
name = "left arm"

[[parts]]
number = 3
name = "right arm"

[[parts]]
number = 4
name = "cover"

[cell]
tls = 4
""",
    encoding="utf-8",
)
optimum = sbc.solve(product)  # c from the file's [cell] tls
for agents in ("single", "multi"):
    ev = sbc.evaluate(sbc.learn(product, agents=agents, seed=1))
    print(f"{agents}: {ev.mean_cycles:.4f} cycles per module, gap {100 * ev.gap:.4f} %")
print(f"optimum: {optimum:.4f} cycles per module on {ev.tls} TLs")
