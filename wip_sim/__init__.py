"""wip_sim: the WIP plant model (eqs 10-22), disturbances, RK4 integration and simulator."""
