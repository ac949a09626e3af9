"""The study of the AUV heading loop, on top of the generic co-simulation master:

- ``metrics``   the heading-step metrics (settling, overshoot, IAE, effort, saturation, bow share);
- ``plotting``  the paper's figures from run logs;
- ``paper``     the paper's claims as numbers;
- ``reproduce`` every scenario and controller, the figures, the tables and the claims checked;
- ``python -m auv_study``  the commands (metrics, plot, reproduce).
"""
