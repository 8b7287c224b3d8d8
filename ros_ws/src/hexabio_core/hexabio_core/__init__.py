"""hexabio_core: the contracts every hexabio package shares.

The hardware interface (``hardware``), the stream table (``streams``), the config schema
base (``schema``), array types (``arrays``), the cycle grid (``lockstep``) and health rules
(``health``): pure, no rclpy. Node plumbing (QoS, parameters, the raw CDR codec, faults)
is in ``nodes``, the only part that imports rclpy.
"""
