"""The commands: one ``clip_rt_<verb>.py`` per console script, each opening with examples of its use."""
