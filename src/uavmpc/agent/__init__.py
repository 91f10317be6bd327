"""What one UAV runs onboard: its controller (``controller``), its state estimator
(``estimation``), its neighbourhood and cell from what it received (``neighbourhood``,
``cells``) and the working regions of the multi-outgoing avoidance (``regions``).

Nothing here knows of a simulation: the harness (``uavmpc.sim``) hands each agent its
measurements and what the network delivered, and applies the commands it returns.
"""
