"""Every ROS node of the stack, thin: message -> :mod:`wip_control.ros` codec -> :mod:`core`
step -> codec -> publish. One module per node: plant, trajectory, reference, controller,
command, recorder, player."""
