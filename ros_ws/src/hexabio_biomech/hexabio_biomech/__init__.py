"""hexabio_biomech: the human-motion library (no rclpy).

ISB anatomical frames (``anatomy``), motion capture files (``mocap``), Grood and Suntay
joint coordinates (``jcs``) and the in-vivo pipeline (``invivo``).
"""
