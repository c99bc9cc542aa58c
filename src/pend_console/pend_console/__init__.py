"""pend_console: the operator console, a web page served by a ROS 2 node (docs/console.md).

The core (:mod:`.core`, :mod:`.prediction`, :mod:`.web`) has no ROS import; :mod:`.console_node`
maps it onto topics, services and parameters, :mod:`.graph` finds the running nodes.
"""
