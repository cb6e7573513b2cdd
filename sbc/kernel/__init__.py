"""The SBC kernel: what every layer shares and nothing above it.

The product and its rules (:mod:`~sbc.kernel.product`), the one cell MDP and its
time-aware form (:mod:`~sbc.kernel.mdp`, :mod:`~sbc.kernel.smdp`,
:mod:`~sbc.kernel.timing`), tasks (:mod:`~sbc.kernel.tasks`), the contracts between
the layers (:mod:`~sbc.kernel.contracts`; the data crossing them in
:mod:`~sbc.kernel.specs`, the segment check in :mod:`~sbc.kernel.validation`, the run
observer in :mod:`~sbc.kernel.observer`), the runtime that drives an interface
(:mod:`~sbc.kernel.runtime`), the exception hierarchy (:mod:`~sbc.kernel.errors`) and
careful file input and output (:mod:`~sbc.kernel.textfile`, :mod:`~sbc.kernel.ranges`,
:mod:`~sbc.kernel.atomic`).
The kernel imports no other SBC package.
"""
