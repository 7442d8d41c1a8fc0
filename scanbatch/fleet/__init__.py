"""Fleets: many recordings in one run, on the cores of one machine or on a Dask cluster, from local folders or
object storage, resumable (see scanbatch.fleet.run.filter_recordings)."""
