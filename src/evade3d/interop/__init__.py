"""Real data in, real tools out: ROS bags (``ros``), MCAP for Foxglove (``mcap_export``),
Water Linked Sonar 3D-15 range images (``wlsonar``) and the ``replay`` command.

Each module needs an optional extra (``pip install 'evade3d[ros]'``, ``[foxglove]``,
``[sonar]``); nothing here is imported by ``import evade3d``, and each module imports its
optional packages only when a function that needs them is called.
"""
