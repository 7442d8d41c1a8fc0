"""The filter job: read a recording, filter its scans in batches, write them beside every original message.

options.py (FilterOptions: what to do), summary.py (RunSummary, TopicSummary: what was done), job.py (run_job),
batching.py (scans into batches), tf_stage.py (transforms and clouds), topics.py (the topics a user names).
"""

from scanbatch.job.job import JobResult, run_job
from scanbatch.job.options import DEFAULT_BATCH_SIZE, FilterOptions
from scanbatch.job.summary import RunSummary, TopicSummary
from scanbatch.job.tf_stage import TfOptions

__all__ = ["DEFAULT_BATCH_SIZE", "FilterOptions", "JobResult", "RunSummary", "TfOptions", "TopicSummary", "run_job"]
