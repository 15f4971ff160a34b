"""A stand-in for the ROS 2 message package composition_interfaces (not on the registry), for
tests only: ``launch_ros.actions`` imports ``composition_interfaces.srv`` for composable nodes,
which the fivesix graph does not use. Anything that tries to load a composable node fails."""
