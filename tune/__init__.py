"""``depthpilot-ground tune``: tune any controller for any vehicle against a campaign distribution
(Optuna driving the campaign's Dask engine)."""
