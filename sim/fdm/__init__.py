"""JSBSim flight dynamics: the one adapter from JSBSim (imperial, structural frame) to SI and local NED."""
