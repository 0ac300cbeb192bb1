"""Robustness campaigns: many in-process flights, planned, flown on an engine, summarised."""

#: the engines a campaign runs on (``sim.campaign.engines``)
ENGINES = ("serial", "local", "dask")
