"""Run a learned strategy on the simulated Franka Panda (PyBullet, no window).

python examples/03_run_pybullet.py   # about 15 s
"""

from pathlib import Path

import sbc

path = Path("sbc-examples/cm.json")
cm = sbc.load(path) if path.exists() else sbc.learn(tls=3, agents="multi", seed=1)
ran = sbc.run(cm, interface="pybullet", seed=4)  # interface="kinematic": no physics
for key in ("assembled", "cycles", "sim_seconds", "collisions", "max_mount_error_mm"):
    print(f"{key}: {ran.figures.get(key)}")
first = ran.result.log[0]
print(f"first task: cycle {first.cycle}, state {list(first.state)}, {first.task.to_dict()}")
