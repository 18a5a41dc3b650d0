"""Job workers: claim a job, run the simulation into its HDF5 file, heartbeat, checkpoint, finish."""
