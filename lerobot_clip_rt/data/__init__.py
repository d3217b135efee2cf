"""The data pipeline: collect (language teleop) -> augment (STA) -> record (one on-disk layout).

``clip-rt-teleop`` (``teleop``) runs the operator (``operator``: scripted; or a person) through
``session`` with a translator (``translate``); ``clip-rt-augment`` (``augmentation``) replays the
demos with STA; ``episodes`` writes, lists and reads every recorded episode. The converters turn
the recordings into LeRobotDatasets.
"""
