"""Flight controllers: pure laws from (state, setpoint) to a wrench request."""
