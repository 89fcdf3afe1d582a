"""The suite's own launcher: the nodes as separate processes, supervised.

``python ros_ws/launcher [NODE ...]`` starts any subset of the suite's five executables the way
``ros2 run`` resolves them (ament index), with the parameter files of ``config/``, remaps and
``-p`` overrides; prefixes each node's output with its name; stops everything on Ctrl-C; reports
a node that dies (exit code or signal) and then stops the rest, or restarts it (``--restart``).

* :mod:`launcher.supervisor`: process supervision, no ROS import (used by the demo and the
  end-to-end benchmark too).
* :mod:`launcher.suite`: the node table of ``config/suite.yaml`` and the command lines.
* :mod:`launcher.names`: namespaces (``--namespace /robot1``) and names resolved in them.
* :mod:`launcher.cli`: the command line.
"""
