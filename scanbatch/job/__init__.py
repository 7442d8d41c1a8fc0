"""The filter job: read a recording, filter its scans in batches, write them beside every original message."""

from scanbatch.job.job import run_filter
from scanbatch.job.options import DEFAULT_BATCH_SIZE, FilterOptions
from scanbatch.job.summary import RunSummary, TopicSummary

__all__ = ["DEFAULT_BATCH_SIZE", "FilterOptions", "RunSummary", "TopicSummary", "run_filter"]
