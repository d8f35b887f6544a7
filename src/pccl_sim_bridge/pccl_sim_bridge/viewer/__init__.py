"""The viewer: a web page (viser) that draws the UR5e from its URDF, live from the contract
topics or from a recording. ``scene`` (shapes and poses), ``display`` (the page) and
``playback`` (a recording's timeline) are ROS-free; ``node`` subscribes; ``app`` is the
``viewer`` command."""
