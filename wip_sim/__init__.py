"""wip_sim: the WIP plant library (no rclpy, nothing from wip_control): model (eqs 10-22),
disturbances, RK4 integration, simulator (integer-ns time, ZOH) and wheel kinematics."""
