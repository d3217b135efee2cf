"""Dataset converters (installed as ``lerobot_clip_rt.converters``): source data -> LeRobotDataset v3.

Every converter writes through ``writer.DatasetWriter``; ``clip-rt-convert <source>`` runs one.
"""
